/* rt_peer: the real-time loop of famsim's `stand run` and the stand of `famsim stand serve`,
 * written in plain C, as the peer of benchmarks/bench_realtime.py.
 *
 * It does the same timing work as famsim on the same machine, at the same priority and
 * pinning, so that what the machine itself allows is measured in the same run:
 *
 *   rt_peer stand --port P [--cpu C] [--fifo PRIO] [--duration S] [--command-timeout S]
 *       a stand on 127.0.0.1:P speaking famsim's wire protocol (src/famsim/hardware/protocol.py):
 *       on a host's hello it sends one 80-byte measurement every period on its own absolute
 *       clock (sleep to 200 us before the sample, then spin reading commands, as famsim's
 *       simulator), applies the newest 40-byte command, slips its clock after a stall longer
 *       than a period (as famsim's), stops on FLAG_STOP. Its "rig" is a first-order lag of the
 *       command (no physics: the timing is the point). It prints "serving ... udp://127.0.0.1:P"
 *       and at the end one JSON line (samples, clock slips, sends later than 100 us / half a
 *       period after their sample time).
 *   rt_peer host --port P --samples N --out FILE [--cpu C] [--fifo PRIO]
 *       famsim's HardwareStand + run loop: hello until the first measurement, deadlines
 *       t0 + k T + T/4 (absolute), sleep to 300 us before each then spin, read every datagram
 *       waiting, wait up to half a period for a late measurement (and move the later deadlines
 *       by as much, as famsim does), a few flops of "control", send the command. FILE gets
 *       five little-endian int64 arrays of the turns (wake, deadline, ready, sent [ns of
 *       CLOCK_MONOTONIC], fresh 0/1), preceded by their count (int64): the benchmark computes
 *       timing.json from them with famsim's own timing_summary, the same definitions.
 *   rt_peer idle [--cpu C] [--fifo PRIO] [--duration S] [--threshold-us U]
 *       cyclictest-like: a 1 kHz absolute clock_nanosleep loop doing nothing; the wake-up
 *       latency of each turn, the turns later than U us (default 100), and each stall over 1 ms
 *       (when it began [ns of CLOCK_MONOTONIC], how long [ns]); one JSON line.
 *
 * With --fifo, every mode also locks its memory and, as famsim does, holds /dev/cpu_dma_latency
 * at 0 (the cores kept out of deep idle states) unless given --shallow-idle 0.
 *
 * Loopback only (127.0.0.1). Build: cc -O2 -o rt_peer rt_peer.c (Linux; -lm not needed).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>
#include <arpa/inet.h>

#define PERIOD_NS 1000000LL
#define MEASUREMENT_SIZE 80
#define COMMAND_SIZE 40
#define KIND_MEASUREMENT 1
#define KIND_COMMAND 2
#define VERSION 1
#define STATUS_VENTED 1
#define STATUS_ENABLED 2
#define STATUS_TIMEOUT 4
#define FLAG_ENABLE 1
#define FLAG_VENT 2
#define FLAG_STOP 4

static int64_t now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000LL + t.tv_nsec;
}

static void sleep_until(int64_t deadline) {
    struct timespec t = {deadline / 1000000000LL, deadline % 1000000000LL};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, NULL) == EINTR) {
    }
}

/* sleep to spin_ns before the deadline, then spin on the clock (famsim's wait_until) */
static int64_t wait_until(int64_t deadline, int64_t spin_ns) {
    if (deadline - now_ns() > spin_ns) sleep_until(deadline - spin_ns);
    int64_t now = now_ns();
    while (now < deadline) now = now_ns();
    return now;
}

static int shallow_idle = 1; /* --shallow-idle 0: leave the cores' idle states alone */

/* pin to cpu, SCHED_FIFO at prio (0: normal scheduler), lock memory; notes to stderr */
static int realtime(int cpu, int prio) {
    int granted = 0;
    if (cpu >= 0) {
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(cpu, &set);
        if (sched_setaffinity(0, sizeof set, &set) != 0) perror("rt_peer: sched_setaffinity");
    }
    if (prio > 0) {
        struct sched_param p = {.sched_priority = prio};
        if (sched_setscheduler(0, SCHED_FIFO, &p) == 0)
            granted = 1;
        else
            perror("rt_peer: SCHED_FIFO refused");
        if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) perror("rt_peer: mlockall");
        /* as famsim's request_realtime: the cores held out of deep idle states (PM QoS), the
         * file kept open for the process's life */
        if (shallow_idle) {
            int fd = open("/dev/cpu_dma_latency", O_WRONLY);
            int32_t zero = 0;
            if (fd < 0 || write(fd, &zero, sizeof zero) != sizeof zero) perror("rt_peer: /dev/cpu_dma_latency");
        }
    }
    return granted;
}

static void put_u16(uint8_t *b, uint16_t v) { memcpy(b, &v, 2); }
static void put_u32(uint8_t *b, uint32_t v) { memcpy(b, &v, 4); }
static void put_u64(uint8_t *b, uint64_t v) { memcpy(b, &v, 8); }
static void put_f64(uint8_t *b, double v) { memcpy(b, &v, 8); }
static uint32_t get_u32(const uint8_t *b) { uint32_t v; memcpy(&v, b, 4); return v; }
static uint16_t get_u16(const uint8_t *b) { uint16_t v; memcpy(&v, b, 2); return v; }
static double get_f64(const uint8_t *b) { double v; memcpy(&v, b, 8); return v; }

static int loopback_socket(int port, int bind_port) {
    int s = socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK, 0);
    if (s < 0) { perror("rt_peer: socket"); exit(2); }
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_port = htons((uint16_t)bind_port)};
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (bind(s, (struct sockaddr *)&a, sizeof a) != 0) { perror("rt_peer: bind"); exit(2); }
    if (port > 0) {
        struct sockaddr_in to = {.sin_family = AF_INET, .sin_port = htons((uint16_t)port)};
        to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        if (connect(s, (struct sockaddr *)&to, sizeof to) != 0) { perror("rt_peer: connect"); exit(2); }
    }
    return s;
}

static int by_value(const void *a, const void *b) {
    int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
    return (x > y) - (x < y);
}

/* ---- the stand --------------------------------------------------------------------------- */
static int stand(int port, int cpu, int prio, double duration, double command_timeout) {
    int s = loopback_socket(0, port);
    struct sockaddr_in me;
    socklen_t len = sizeof me;
    getsockname(s, (struct sockaddr *)&me, &len);
    printf("rt_peer stand: serving a C stand on udp://127.0.0.1:%d\n", ntohs(me.sin_port));
    fflush(stdout);
    struct sockaddr_in host;
    socklen_t host_len = sizeof host;
    uint8_t in[2048], out[MEASUREMENT_SIZE];
    struct pollfd pfd = {.fd = s, .events = POLLIN};
    if (poll(&pfd, 1, 300000) <= 0) { fprintf(stderr, "rt_peer stand: no hello\n"); return 2; }
    if (recvfrom(s, in, sizeof in, 0, (struct sockaddr *)&host, &host_len) < 0) return 2;
    int granted = realtime(cpu, prio);
    int64_t samples = (int64_t)(duration * 1e9 / PERIOD_NS);
    int64_t *lateness_of = calloc((size_t)samples + 1, sizeof(int64_t));
    if (!lateness_of) return 2;
    memset(lateness_of, 0, ((size_t)samples + 1) * sizeof(int64_t)); /* touched now, not in the loop */
    int64_t timeout_samples = (int64_t)(command_timeout * 1e9 / PERIOD_NS);
    int64_t start = now_ns(), slips = 0, late_100us = 0, late_half = 0, max_late = 0;
    int64_t last_command = 0, k = 0;
    uint32_t held_sequence = 0;
    double held = 0.0, position = 0.0118, pressure = 3e5;
    int vented = 0, enabled = 0, stop = 0, timed_out = 0;
    for (k = 0; k < samples && !stop; k++) {
        int64_t deadline = start + k * PERIOD_NS;
        int64_t late = now_ns() - deadline;
        if (late > PERIOD_NS) { start += late; deadline += late; slips++; }
        if (deadline - now_ns() > 200000) sleep_until(deadline - 200000);
        for (;;) { /* spin to the sample time, reading commands (famsim's simulator does) */
            ssize_t n;
            while ((n = recv(s, in, sizeof in, 0)) > 0) {
                if (n != COMMAND_SIZE || in[0] != 'F' || in[1] != 'M' || in[3] != KIND_COMMAND) continue;
                uint32_t sequence = get_u32(in + 4);
                if (sequence == 0) { last_command = k; continue; }
                if (sequence <= held_sequence) continue;
                held_sequence = sequence;
                last_command = k;
                uint16_t flags = get_u16(in + 12);
                if (flags & FLAG_STOP) stop = 1;
                if ((flags & FLAG_VENT) || !(flags & FLAG_ENABLE)) vented = 1;
                else if (!vented) { enabled = 1; held = get_f64(in + 24); }
            }
            if (now_ns() >= deadline) break;
        }
        if (!vented && k - last_command >= timeout_samples) vented = timed_out = 1;
        double applied = vented ? -10.0 : held;
        int64_t sent = now_ns();
        memset(out, 0, sizeof out);
        out[0] = 'F'; out[1] = 'M'; out[2] = VERSION; out[3] = KIND_MEASUREMENT;
        put_u32(out + 4, (uint32_t)k);
        put_u64(out + 8, (uint64_t)(sent - start));
        put_u16(out + 16, (vented ? STATUS_VENTED : 0) | (enabled && !vented ? STATUS_ENABLED : 0) |
                              (timed_out ? STATUS_TIMEOUT : 0));
        out[18] = 1;
        put_u32(out + 20, held_sequence);
        put_f64(out + 24, position);
        put_f64(out + 32, pressure);
        put_f64(out + 48, 100.0);
        put_f64(out + 64, applied);
        sendto(s, out, sizeof out, 0, (struct sockaddr *)&host, host_len);
        int64_t lateness = sent - deadline;
        lateness_of[k] = lateness;
        if (lateness > max_late) max_late = lateness;
        if (lateness > 100000) late_100us++;
        if (lateness > PERIOD_NS / 2) late_half++;
        /* the "rig": a first-order lag of the command, bounded (stays inside famsim's limits) */
        position += 1e-3 * (0.0118 + 1e-4 * applied - position);
        pressure += 1e-3 * (3e5 + 1e4 * applied - pressure);
        if (vented && k - last_command > 1000) break;
    }
    qsort(lateness_of, (size_t)k, sizeof(int64_t), by_value);
    printf("{\"program\": \"rt_peer stand\", \"send_lateness_p50_s\": %.9f, \"send_lateness_p99_s\": %.9f, "
           "\"samples\": %lld, \"clock_slips\": %lld, ",
           k ? lateness_of[k / 2] * 1e-9 : 0.0, k ? lateness_of[(k * 99) / 100] * 1e-9 : 0.0, (long long)k,
           (long long)slips);
    printf(
           "\"sends_late_over_100us\": %lld, \"sends_late_over_half_period\": %lld, "
           "\"send_lateness_max_s\": %.9f, \"realtime_priority\": %s, \"vented\": %s}\n",
           (long long)late_100us, (long long)late_half, max_late * 1e-9,
           granted ? "true" : "false", vented ? "true" : "false");
    return 0;
}

/* ---- the host ---------------------------------------------------------------------------- */
typedef struct {
    int s;
    int64_t newest; /* sequence of the newest measurement */
    int fresh;
    double position;
    uint32_t answered;
} Host;

static void drain(Host *h) {
    uint8_t in[2048];
    ssize_t n;
    h->fresh = 0;
    while ((n = recv(h->s, in, sizeof in, 0)) > 0) {
        if (n != MEASUREMENT_SIZE || in[0] != 'F' || in[1] != 'M' || in[2] != VERSION || in[3] != KIND_MEASUREMENT) {
            fprintf(stderr, "rt_peer host: a datagram that is not a famsim measurement\n");
            exit(2);
        }
        int64_t sequence = get_u32(in + 4);
        if (sequence <= h->newest) continue;
        h->newest = sequence;
        h->fresh = 1;
        h->position = get_f64(in + 24);
    }
}

static void command(Host *h, uint32_t sequence, double voltage, uint16_t flags) {
    uint8_t out[COMMAND_SIZE] = {'F', 'M', VERSION, KIND_COMMAND};
    put_u32(out + 4, sequence);
    put_u32(out + 8, (uint32_t)(h->newest < 0 ? 0 : h->newest));
    put_u16(out + 12, flags);
    out[14] = 1;
    put_u64(out + 16, (uint64_t)now_ns());
    put_f64(out + 24, voltage);
    send(h->s, out, sizeof out, 0);
}

static int host(int port, int64_t samples, const char *path, int cpu, int prio) {
    Host h = {.s = loopback_socket(port, 0), .newest = -1};
    int64_t turns = 2 * (samples + 1);
    int64_t *times = calloc((size_t)(5 * turns), sizeof(int64_t));
    int64_t *wake = times, *deadline = times + turns, *ready = times + 2 * turns, *sent = times + 3 * turns,
            *fresh = times + 4 * turns;
    if (!times) return 2;
    memset(times, 0, (size_t)(5 * turns) * sizeof(int64_t)); /* touched now, not in the loop */
    int granted = realtime(cpu, prio);
    int64_t give_up = now_ns() + 2000000000LL, start = 0;
    while (h.newest < 0) { /* hello until the first measurement */
        if (now_ns() > give_up) { fprintf(stderr, "rt_peer host: the stand did not answer\n"); return 2; }
        command(&h, 0, 0.0, 0);
        struct pollfd pfd = {.fd = h.s, .events = POLLIN};
        if (poll(&pfd, 1, 50) > 0) drain(&h);
    }
    start = now_ns();
    uint32_t sequence = 0;
    int64_t resync = 0, k, sample = 0;
    double integral = 0.0, previous = 0.0;
    for (k = 0; k < turns; k++) {
        int64_t wake_k, deadline_k, ready_k;
        if (k == 0) {
            wake_k = deadline_k = ready_k = start;
            h.fresh = 1;
        } else {
            sample++;
            deadline_k = start + sample * PERIOD_NS + PERIOD_NS / 4;
            wake_k = wait_until(deadline_k, 300000);
            drain(&h);
            if (!h.fresh) { /* up to half a period for a late one; follow the stand's clock */
                int64_t limit = deadline_k + PERIOD_NS / 2, now = now_ns();
                while (now < limit) { /* ppoll: to the nanosecond, as famsim's select to the microsecond */
                    struct pollfd pfd = {.fd = h.s, .events = POLLIN};
                    struct timespec left = {(limit - now) / 1000000000LL, (limit - now) % 1000000000LL};
                    int ready_fd = ppoll(&pfd, 1, &left, NULL);
                    now = now_ns();
                    if (ready_fd > 0) {
                        drain(&h);
                        if (h.fresh) { start += now - deadline_k; resync++; break; }
                    }
                }
            }
            ready_k = now_ns();
        }
        /* a PI law on the position: the compiled controller step's order of work */
        double error = 0.0118 - h.position;
        integral += error * 1e-3;
        double u = h.fresh ? 50.0 * error + 10.0 * integral : previous;
        previous = u;
        command(&h, ++sequence, u, FLAG_ENABLE);
        wake[k] = wake_k;
        deadline[k] = deadline_k;
        ready[k] = ready_k;
        sent[k] = now_ns();
        fresh[k] = h.fresh;
        if (h.newest >= samples) { k++; break; }
    }
    for (int i = 0; i < 3; i++) command(&h, ++sequence, -0.0, FLAG_VENT | FLAG_STOP);
    FILE *f = fopen(path, "wb");
    if (!f) { perror(path); return 2; }
    int64_t count = k;
    fwrite(&count, sizeof count, 1, f);
    for (int a = 0; a < 5; a++) fwrite(times + a * turns, sizeof(int64_t), (size_t)count, f);
    fclose(f);
    printf("{\"program\": \"rt_peer host\", \"turns\": %lld, \"newest\": %lld, \"resynchronized\": %lld, "
           "\"realtime_priority\": %s, \"pinned_cpu\": %d}\n",
           (long long)count, (long long)h.newest, (long long)resync, granted ? "true" : "false", cpu);
    return 0;
}

/* ---- the idle loop ----------------------------------------------------------------------- */
static int idle(int cpu, int prio, double duration, double threshold_us) {
    int granted = realtime(cpu, prio);
    int64_t turns = (int64_t)(duration * 1e9 / PERIOD_NS), over = 0, over_1ms = 0, max_latency = 0;
    int64_t *latency = calloc((size_t)turns, sizeof(int64_t));
    if (!latency) return 2;
    memset(latency, 0, (size_t)turns * sizeof(int64_t));
    enum { KEPT = 2000 };
    static int64_t stall_at[KEPT], stall_ns[KEPT]; /* the stalls over 1 ms: when, how long */
    int64_t threshold = (int64_t)(threshold_us * 1e3), start = now_ns() + PERIOD_NS;
    for (int64_t k = 0; k < turns; k++) {
        int64_t deadline = start + k * PERIOD_NS;
        sleep_until(deadline);
        int64_t l = now_ns() - deadline;
        latency[k] = l;
        if (l > threshold) over++;
        if (l > PERIOD_NS) {
            if (over_1ms < KEPT) { stall_at[over_1ms] = deadline; stall_ns[over_1ms] = l; }
            over_1ms++;
        }
        if (l > max_latency) max_latency = l;
    }
    /* p99 by counting: latencies into 1 us bins up to 100 ms */
    enum { BINS = 100000 };
    int64_t *bins = calloc(BINS, sizeof(int64_t)), seen = 0, p50 = -1, p99 = -1;
    for (int64_t k = 0; k < turns; k++) {
        int64_t b = latency[k] / 1000;
        bins[b < 0 ? 0 : (b >= BINS ? BINS - 1 : b)]++;
    }
    for (int64_t b = 0; b < BINS; b++) {
        seen += bins[b];
        if (p50 < 0 && seen * 2 >= turns) p50 = b;
        if (p99 < 0 && seen * 100 >= turns * 99) { p99 = b; break; }
    }
    printf("{\"program\": \"rt_peer idle\", \"cpu\": %d, \"turns\": %lld, \"threshold_s\": %.9f, "
           "\"wakeups_over_threshold\": %lld, \"wakeups_over_1ms\": %lld, \"latency_p50_s\": %.9f, "
           "\"latency_p99_s\": %.9f, \"latency_max_s\": %.9f, \"realtime_priority\": %s, "
           "\"stalls_over_1ms_ns\": [",
           cpu, (long long)turns, threshold * 1e-9, (long long)over, (long long)over_1ms, p50 * 1e-6, p99 * 1e-6,
           max_latency * 1e-9, granted ? "true" : "false");
    for (int64_t i = 0; i < over_1ms && i < KEPT; i++)
        printf("%s[%lld, %lld]", i ? ", " : "", (long long)stall_at[i], (long long)stall_ns[i]);
    printf("]}\n");
    return 0;
}

static const char *option(int argc, char **argv, const char *name, const char *fallback) {
    for (int i = 2; i + 1 < argc; i++)
        if (strcmp(argv[i], name) == 0) return argv[i + 1];
    return fallback;
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: rt_peer stand|host|idle [options] (see the file's head)\n");
        return 2;
    }
    int cpu = atoi(option(argc, argv, "--cpu", "-1"));
    int prio = atoi(option(argc, argv, "--fifo", "0"));
    shallow_idle = atoi(option(argc, argv, "--shallow-idle", "1"));
    if (strcmp(argv[1], "stand") == 0)
        return stand(atoi(option(argc, argv, "--port", "0")), cpu, prio, atof(option(argc, argv, "--duration", "65")),
                     atof(option(argc, argv, "--command-timeout", "1")));
    if (strcmp(argv[1], "host") == 0)
        return host(atoi(option(argc, argv, "--port", "0")), atoll(option(argc, argv, "--samples", "60000")),
                    option(argc, argv, "--out", "rt_peer_host.bin"), cpu, prio);
    if (strcmp(argv[1], "idle") == 0)
        return idle(cpu, prio, atof(option(argc, argv, "--duration", "60")),
                    atof(option(argc, argv, "--threshold-us", "100")));
    fprintf(stderr, "rt_peer: unknown mode %s (stand, host or idle)\n", argv[1]);
    return 2;
}
