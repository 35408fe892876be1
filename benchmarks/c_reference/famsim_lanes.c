/*
 * Lanes build of the C reference (issue 17, part 2: feasibility of SIMD across runs).
 *
 * famsim_ref.c advances one run; this program advances LANES runs of one case's model
 * combination in lock step, structure of arrays: every plant parameter is an array over the
 * lanes (lane index innermost), every RK stage is one loop over the lanes, and the model
 * codes are compile-time constants (build with famsim_ref.c's -DSPECIALISED -DSPEC_...
 * flags). The loop body is branch-free (selects), so that the compiler can vectorise it
 * (check with -fopt-info-vec). The per-sample controller (qSMC's filters and law, the
 * sensors' quantization, one sample of delay) stays scalar, lane by lane, reusing
 * famsim_ref.c's functions; the reference trajectory is evaluated once per sample for all
 * lanes (one trajectory per batch).
 *
 * The orifice valve's subsonic shape needs log and exp. glibc's vector forms (libmvec) round
 * differently from its scalar libm in the last bits, so by default they are computed by the
 * scalar libm, lane by lane, in a loop of their own between two vectorised passes: the
 * record stays bit-identical to famsim's. With -DVECTOR_MATH the vector forms
 * (_ZGVeN8v_log/_ZGVeN8v_exp, libmvec's AVX-512 variants) are called instead, to measure
 * what they would save and by how much the record then differs.
 *
 * Lanes differ: lane l's plant is the case's with the moving mass, the tube's stiffness and
 * C1 scaled by (1 + 0.01 (l mod 7)), so that each lane follows its own trajectory; with
 * "check" the program also runs famsim_ref.c's scalar loop on each lane's plant and compares
 * the records bit for bit.
 *
 * Build: cc -std=c99 -O3 -march=native -ffp-contract=off -DSPECIALISED -DSPEC_...=..
 *        [-DLANES=16] [-DVECTOR_MATH] -o famsim_lanes famsim_lanes.c -lm [-lmvec]
 * Usage: famsim_lanes CASE_FILE REPEAT [check]
 *   prints {"lanes": n, "cpu_s": [...], "times_s": [...], "scalar_cpu_s": [...],
 *           "statuses": [...], "rows": [...], "identical": n, "max_abs": [x, v, P, u]}
 *   (CPU and wall seconds of each lock-step call of LANES runs; of each scalar run)
 */
#define main famsim_ref_main
#include "famsim_ref.c"
#undef main

#ifndef SPECIALISED
#error "build the lanes reference with -DSPECIALISED and the case's -DSPEC_... codes"
#endif
#ifndef LANES
#define LANES 16
#endif
#define W LANES

#ifdef VECTOR_MATH
#include <immintrin.h>
__m512d _ZGVeN8v_log(__m512d);
__m512d _ZGVeN8v_exp(__m512d);
#endif

/* The prepared plant across lanes: parameters and parameter-only subexpressions. */
typedef struct {
    double relaxed_length[W], braid_length[W], per_area[W], dead_volume[W];
    double stiffness[W], c1[W], c2[W], c3[W], wall_thickness[W], rubber_volume[W], relaxed_length_squared[W];
    double hoop_denominator_squared[W], diameter_denominator[W];
    double friction_normal[W]; /* mu * contact points * contact area, famsim's left-to-right product */
    double braid_stiffness[W], braid_volume_denominator[W];
    double supply_pressure[W], atmospheric_pressure[W], polytropic_index[W], gas_constant[W], temperature[W];
    double flow_gain[W], limit_band[W], valve_area[W] /* Cd * area gain */, sqrt_temperature[W];
    double max_command[W], moving_mass[W], damping[W], environment_stiffness[W];
    double environment_rest_contraction[W], gravity_force[W], contraction_stop[W], decay[W];
} Lanes;

static void prepare_lane(Lanes *q, int l, const Plant *p, double dt)
{
    q->relaxed_length[l] = p->relaxed_length;
    q->braid_length[l] = p->braid_length;
    q->per_area[l] = p->per_area;
    q->dead_volume[l] = p->dead_volume;
    q->stiffness[l] = p->stiffness;
    q->c1[l] = p->c1;
    q->c2[l] = p->c2;
    q->c3[l] = p->c3;
    q->wall_thickness[l] = p->wall_thickness;
    q->rubber_volume[l] = p->rubber_volume;
    q->relaxed_length_squared[l] = p->relaxed_length_squared;
    q->hoop_denominator_squared[l] = p->hoop_denominator_squared;
    q->diameter_denominator[l] = p->diameter_denominator;
    q->friction_normal[l] = p->friction_coefficient * p->contact_points * p->contact_area;
    q->braid_stiffness[l] = p->braid_stiffness;
    q->braid_volume_denominator[l] = p->braid_volume_denominator;
    q->supply_pressure[l] = p->supply_pressure;
    q->atmospheric_pressure[l] = p->atmospheric_pressure;
    q->polytropic_index[l] = p->polytropic_index;
    q->gas_constant[l] = p->gas_constant;
    q->temperature[l] = p->temperature;
    q->flow_gain[l] = p->flow_gain;
    q->limit_band[l] = p->limit_band;
    q->valve_area[l] = p->discharge_coefficient * p->area_gain;
    q->sqrt_temperature[l] = p->sqrt_temperature;
    q->max_command[l] = p->max_command;
    q->moving_mass[l] = p->moving_mass;
    q->damping[l] = p->damping;
    q->environment_stiffness[l] = p->environment_stiffness;
    q->environment_rest_contraction[l] = p->environment_rest_contraction;
    q->gravity_force[l] = p->gravity_force;
    q->contraction_stop[l] = p->contraction_stop;
    q->decay[l] = p->lag_rate > 0.0 ? exp(-p->lag_rate * dt) : 0.0;
}

static inline double select(int condition, double yes, double no) { return condition ? yes : no; }

/* famsim.plant.derivatives for all lanes: (xd, xdd, Pd), the same expressions as famsim_ref.c's
 * derivatives() with its branches written as selects. Pass 1 goes up to the orifice's
 * pressure ratio, pass 2 takes its logarithm and exponential, pass 3 finishes. */
static void derivatives_lanes(const Lanes *restrict q, const double *restrict x, const double *restrict v,
                              const double *restrict P, const double *restrict u, double *restrict rx,
                              double *restrict rv, double *restrict rp)
{
    double per_flow_[W], command_[W], scale_[W], ratio_[W], seventh_[W];
    (void)scale_;
    (void)ratio_;
    (void)seventh_;
    for (int l = 0; l < W; l++) {
        double command = fmin2(fmax2(u[l], -q->max_command[l]), q->max_command[l]);
        int fill = command >= 0.0;
        double length = q->relaxed_length[l] - x[l];
        double braid = q->braid_length[l];
#if SPEC_BRAID
        double load = fmax2(P[l], 0.0);
        double denominator = 1.0 - q->braid_length[l] * load * length / q->braid_stiffness[l];
        braid = select(denominator <= 0.0, INFINITY, q->braid_length[l] / denominator);
#endif
        /* chamber_volume_at */
        double along_length = (braid * braid - 3.0 * length * length) * q->per_area[l];
        double total = length * (braid * braid - length * length) * q->per_area[l] + q->dead_volume[l];
        double per_contraction, per_pressure;
#if SPEC_BRAID
        {
            int loaded = !(P[l] <= 0.0);
            double scale = braid * braid / q->braid_stiffness[l];
            double braid_per_pressure = select(loaded, scale * length, 0.0);
            double braid_per_length = select(loaded, scale * P[l], 0.0);
            double along_braid = braid * length / q->braid_volume_denominator[l];
            per_contraction = -(along_length + along_braid * braid_per_length);
            per_pressure = along_braid * braid_per_pressure;
        }
#else
        per_contraction = -along_length;
        per_pressure = 0.0;
#endif
#if SPEC_FLUID != 0
#error "the lanes reference has the pneumatic chamber only"
#endif
        double absolute = P[l] + q->atmospheric_pressure[l], gamma = q->polytropic_index[l];
        double scale = gamma / (total + gamma * absolute * per_pressure);
        double drift = -scale * absolute * per_contraction * v[l];
        double per_flow = scale * q->gas_constant[l] * q->temperature[l];
        /* force */
        double external = q->gravity_force[l]
                          + (q->environment_stiffness[l] * (x[l] - q->environment_rest_contraction[l]) + 0.0);
        double actuation = P[l] * ((3.0 * length * length - braid * braid) * q->per_area[l]);
        double friction = 0.0;
#if SPEC_FRICTION == 1 /* FRICTION_SEED (enum values are not seen by #if) */
        {
            double sliding = v[l] * (1.0 + length / sqrt(braid * braid - length * length));
            double normal = q->friction_normal[l] * fmax2(P[l], 0.0);
            friction = normal * sliding;
        }
#elif SPEC_FRICTION != 0
#error "the lanes reference has no Coulomb friction"
#endif
        double tube;
#if SPEC_TUBE == 0 /* LINEAR_TUBE */
        tube = q->stiffness[l] * x[l];
#elif SPEC_TUBE == 1 /* MOONEY_RIVLIN */
        {
            double free_ = braid * braid - length * length;
            double inverse_length = 1.0 / length;
            double qq = length / free_;
            double L0_squared = q->relaxed_length_squared[l];
            double axial_squared = length * length / L0_squared;
            double hoop_squared = free_ / q->hoop_denominator_squared[l];
            double radial_squared = 1.0 / (axial_squared * hoop_squared);
            double inverse_axial_squared = L0_squared * inverse_length * inverse_length;
            double inverse_hoop_squared = axial_squared * radial_squared;
            double radial_rate = qq - inverse_length;
            double first_rate = 2.0 * (axial_squared * inverse_length - qq * hoop_squared
                                       + radial_rate * radial_squared);
            double second_rate = -2.0 * (inverse_length * inverse_axial_squared - qq * inverse_hoop_squared
                                         + radial_rate * axial_squared * hoop_squared);
            double mooney = -q->rubber_volume[l] * (q->c1[l] * first_rate + q->c2[l] * second_rate);
            double diameter = sqrt(braid * braid - length * length) / q->diameter_denominator[l];
            double constraint = q->c3[l] * P[l] * PI * diameter * q->wall_thickness[l];
            tube = mooney + constraint;
        }
#else
#error "the lanes reference has the linear and Mooney-Rivlin tubes only"
#endif
        double force = actuation - tube - q->damping[l] * v[l] - friction - external;
        double stop = q->contraction_stop[l];
        int resting = (x[l] <= 0.0) & (v[l] <= 0.0) & (force < 0.0);
        int stopped = (stop > 0.0) & (x[l] >= stop) & (v[l] >= 0.0) & (force > 0.0);
        rx[l] = v[l];
        rv[l] = select(resting | stopped, 0.0, force / q->moving_mass[l]);
        command_[l] = command;
        per_flow_[l] = per_flow;
        double gain;
#if SPEC_VALVE == 0 /* LINEAR_VALVE */
        {
            double margin = select(fill, q->supply_pressure[l] - P[l], P[l]);
            double fraction = fmin2(fmax2(margin / q->limit_band[l], 0.0), 1.0);
            gain = q->flow_gain[l] * fraction;
            rp[l] = drift + per_flow * gain * command;
        }
#elif SPEC_VALVE == 1 /* ORIFICE_VALVE */
        {
            double chamber = P[l] + q->atmospheric_pressure[l];
            double upstream = select(fill, q->supply_pressure[l] + q->atmospheric_pressure[l], chamber);
            double downstream = select(fill, chamber, q->atmospheric_pressure[l]);
            int reverse = downstream > upstream;
            double high = select(reverse, downstream, upstream), low = select(reverse, upstream, downstream);
            scale_[l] = select(reverse, -1.0, 1.0) * high / q->sqrt_temperature[l];
            ratio_[l] = low / high;
            rp[l] = drift; /* completed in pass 3 */
        }
#else
#error "the lanes reference has the linear and orifice valves only"
#endif
        (void)gain;
    }
#if SPEC_VALVE == 1
    /* pass 2: the subsonic shape's 7th root, exp(log(r) / 7) */
#ifdef VECTOR_MATH
    for (int l = 0; l < W; l += 8) {
        __m512d r = _mm512_loadu_pd(ratio_ + l);
        __m512d s = _ZGVeN8v_exp(_mm512_mul_pd(_ZGVeN8v_log(r), _mm512_set1_pd(1.0 / 7.0)));
        _mm512_storeu_pd(seventh_ + l, s);
    }
#else
    for (int l = 0; l < W; l++) {
        double ratio = ratio_[l];
        seventh_[l] = ratio > CRITICAL_PRESSURE_RATIO && ratio <= SUBSONIC_LINEAR_RATIO
                          ? exp(log(ratio) * (1.0 / 7.0))
                          : 0.0;
    }
#endif
    /* pass 3 */
    for (int l = 0; l < W; l++) {
        double ratio = ratio_[l], scale = scale_[l], seventh = seventh_[l];
        double two_sevenths = seventh * seventh;
        double shape = two_sevenths * two_sevenths * seventh * sqrt(1.0 - two_sevenths);
        double choked = CHOKED_FLOW_CONSTANT * scale;
        double subsonic = SUBSONIC_FLOW_CONSTANT * scale * shape;
        double edge = scale * edge_flow * (1.0 - ratio) / (1.0 - SUBSONIC_LINEAR_RATIO);
        double flux = select(ratio <= CRITICAL_PRESSURE_RATIO, choked,
                             select(ratio <= SUBSONIC_LINEAR_RATIO, subsonic, edge));
        double gain = q->valve_area[l] * flux;
        rp[l] = rp[l] + per_flow_[l] * gain * command_[l];
    }
#endif
}

/* check_state for all lanes: 0 or the failure status */
static inline int lane_status(const Lanes *q, int l, double x, double v, double P, double valve)
{
    int finite = isfinite(x) && isfinite(v) && isfinite(P) && isfinite(valve);
    double length = q->relaxed_length[l] - x, braid = q->braid_length[l];
#if SPEC_BRAID
    double load = fmax2(P, 0.0);
    double denominator = 1.0 - q->braid_length[l] * load * length / q->braid_stiffness[l];
    braid = select(denominator <= 0.0, INFINITY, q->braid_length[l] / denominator);
#endif
    int status = length <= braid * inverse_sqrt3 ? STATUS_BRAID_LIMIT : STATUS_SUCCESS;
    status = isfinite(braid) ? status : STATUS_NON_FINITE;
    status = P + q->atmospheric_pressure[l] < 0.0 ? STATUS_NEGATIVE_PRESSURE : status;
    return finite ? status : STATUS_NON_FINITE;
}

/* famsim_ref.c's advance() for all lanes; lanes with a status are left as they are */
static void advance_lanes(const Lanes *restrict q, const double *restrict command, double dt, int steps,
                          double *restrict x, double *restrict v, double *restrict P, double *restrict valve,
                          int *restrict status)
{
    const double b0 = 1.0 / 6.0, b1 = 1.0 / 3.0, b2 = 1.0 / 3.0, b3 = 1.0 / 6.0;
    double kx1[W], kv1[W], kp1[W], kx2[W], kv2[W], kp2[W], kx3[W], kv3[W], kp3[W], kx4[W], kv4[W], kp4[W];
    double sx[W], sv[W], sp[W];
    for (int step = 0; step < steps; step++) {
        for (int l = 0; l < W; l++) valve[l] = select(status[l] == 0, command[l] + q->decay[l] * (valve[l] - command[l]), valve[l]);
        derivatives_lanes(q, x, v, P, valve, kx1, kv1, kp1);
        for (int l = 0; l < W; l++) {
            sx[l] = x[l] + dt * (0.5 * kx1[l]);
            sv[l] = v[l] + dt * (0.5 * kv1[l]);
            sp[l] = P[l] + dt * (0.5 * kp1[l]);
        }
        derivatives_lanes(q, sx, sv, sp, valve, kx2, kv2, kp2);
        for (int l = 0; l < W; l++) {
            sx[l] = x[l] + dt * (0.5 * kx2[l]);
            sv[l] = v[l] + dt * (0.5 * kv2[l]);
            sp[l] = P[l] + dt * (0.5 * kp2[l]);
        }
        derivatives_lanes(q, sx, sv, sp, valve, kx3, kv3, kp3);
        for (int l = 0; l < W; l++) {
            sx[l] = x[l] + dt * kx3[l];
            sv[l] = v[l] + dt * kv3[l];
            sp[l] = P[l] + dt * kp3[l];
        }
        derivatives_lanes(q, sx, sv, sp, valve, kx4, kv4, kp4);
        for (int l = 0; l < W; l++) {
            double nx = x[l] + dt * (b0 * kx1[l] + b1 * kx2[l] + b2 * kx3[l] + b3 * kx4[l]);
            double nv = v[l] + dt * (b0 * kv1[l] + b1 * kv2[l] + b2 * kv3[l] + b3 * kv4[l]);
            double np = P[l] + dt * (b0 * kp1[l] + b1 * kp2[l] + b2 * kp3[l] + b3 * kp4[l]);
            /* enforce_stop */
            int below = nx < 0.0;
            nv = select(below && nv < 0.0, 0.0, nv);
            nx = select(below, 0.0, nx);
            double stop = q->contraction_stop[l];
            int beyond = stop > 0.0 && nx > stop;
            nv = select(beyond && nv > 0.0, 0.0, nv);
            nx = select(beyond, stop, nx);
            int alive = status[l] == 0;
            x[l] = select(alive, nx, x[l]);
            v[l] = select(alive, nv, v[l]);
            P[l] = select(alive, np, P[l]);
            status[l] = alive ? lane_status(q, l, nx, nv, np, valve[l]) : status[l];
        }
    }
}

/* famsim_ref.c's run_closed_loop for the lanes' plants (qSMC/PISMC only) */
static void run_lanes(const Case *cs, const Plant *plants, const Lanes *q, double **records, int *rows,
                      int *statuses)
{
    double x[W], v[W], P[W], valve[W], command[W], pending[W], reference[4];
    static double state[W][CONTROLLER_STATE];
    double sample_period = cs->steps * cs->dt;
    int samples = cs->samples, alive_count = 0;
    for (int l = 0; l < W; l++) {
        const Plant *p = &plants[l];
        double z[4];
        for (int i = 0; i < 4; i++) z[i] = cs->z0[i];
        for (int i = 0; i < (samples + 1) * RECORD_COLUMNS; i++) records[l][i] = NAN;
        enforce_stop(z, p);
        double tension = interaction_force(0.0, z[0], p);
        for (int i = 0; i < CONTROLLER_STATE; i++) state[l][i] = 0.0;
        double settled_position = quantize(z[0], cs->position_resolution);
        double settled_tension = quantize(tension, cs->force_resolution);
        filter_settle(cs->coefficients, POSITION_FILTER, state[l], settled_position);
        for (int block = 1; block < FILTERS; block++) filter_settle(cs->coefficients, block, state[l], 0.0);
        state[l][PREVIOUS_POSITION] = settled_position;
        state[l][PREVIOUS_VELOCITY] = 0.0;
        state[l][PREVIOUS_FORCE] = settled_tension;
        statuses[l] = check_state(z, p);
        rows[l] = 0;
        x[l] = z[0], v[l] = z[1], P[l] = z[2], valve[l] = z[3], pending[l] = 0.0, command[l] = 0.0;
        alive_count += statuses[l] == 0;
    }
    for (int k = 0; k <= samples && alive_count > 0; k++) {
        double time = k * sample_period, surface;
        reference_at(cs->segments, cs->segment_count, time, reference);
        for (int l = 0; l < W; l++) {
            if (statuses[l] != 0) continue;
            const Plant *p = &plants[l];
            double tension = interaction_force(time, x[l], p);
            double measured_position = quantize(x[l], cs->position_resolution);
            double measured_pressure = quantize(P[l], cs->pressure_resolution);
            double measured_tension = quantize(tension, cs->force_resolution);
            double out_command = controller_step(LAW(cs), cs->gains, cs->coefficients, state[l], time,
                                                 measured_position, measured_pressure, measured_tension, reference,
                                                 sample_period, &cs->model, &surface);
            double applied = out_command;
            if (cs->delay == 1) {
                applied = pending[l];
                pending[l] = out_command;
            }
            command[l] = applied;
            double *out = records[l] + (size_t)k * RECORD_COLUMNS;
            out[R_TIME] = time;
            out[R_CONTRACTION] = x[l];
            out[R_VELOCITY] = v[l];
            out[R_PRESSURE] = P[l];
            out[R_COMMAND] = saturate_command(applied, p);
            out[R_DESIRED] = reference[0];
            out[R_DESIRED_VELOCITY] = reference[1];
            out[R_DESIRED_ACCELERATION] = reference[2];
            out[R_DESIRED_JERK] = reference[3];
            out[R_MEASURED_POSITION] = measured_position;
            out[R_MEASURED_PRESSURE] = measured_pressure;
            out[R_MEASURED_TENSION] = measured_tension;
            out[R_SURFACE] = surface;
            out[R_TENSION] = tension;
            out[R_VALVE] = valve[l];
            rows[l] = k + 1;
        }
        if (k == samples) break;
        advance_lanes(q, command, cs->dt, cs->steps, x, v, P, valve, statuses);
        alive_count = 0;
        for (int l = 0; l < W; l++) alive_count += statuses[l] == 0;
    }
}

static void vary(Plant *p, int l)
{
    double factor = 1.0 + 0.01 * (l % 7);
    p->moving_mass *= factor;
    p->stiffness *= factor;
    p->c1 *= factor;
    derive(p);
}

int main(int argc, char **argv)
{
    static Case cs;
    static Plant plants[W];
    static Lanes q;
    if (argc < 3) fail("usage: famsim_lanes CASE_FILE REPEAT [check]", NULL);
    inverse_sqrt3 = 1.0 / sqrt(3.0);
    edge_flow = SUBSONIC_FLOW_CONSTANT * pow(SUBSONIC_LINEAR_RATIO, 1.0 / HEAT_CAPACITY_RATIO)
                * sqrt(1.0 - pow(SUBSONIC_LINEAR_RATIO, (HEAT_CAPACITY_RATIO - 1.0) / HEAT_CAPACITY_RATIO));
    read_case(argv[1], &cs);
    if (cs.law != LAW_QSMC) fail("the lanes reference has the qSMC/PISMC law only", NULL);
    if (cs.plant.disturbance_count != 0) fail("the lanes reference has no disturbance table", NULL);
    if (cs.delay > 1) fail("the lanes reference has a computational delay of 0 or 1 sample only", NULL);
    int repeat = atoi(argv[2]), check = argc > 3 && strcmp(argv[3], "check") == 0;
    if (repeat < 1) fail("REPEAT must be at least 1", NULL);
    for (int l = 0; l < W; l++) {
        plants[l] = cs.plant;
        vary(&plants[l], l);
        prepare_lane(&q, l, &plants[l], cs.dt);
    }
    size_t cells = (size_t)(cs.samples + 1) * RECORD_COLUMNS;
    double *records[W];
    int rows[W], statuses[W];
    double *wall = malloc(repeat * sizeof(double)), *cpu = malloc(repeat * sizeof(double));
    double *scalar_cpu = malloc(repeat * sizeof(double));
    for (int r = 0; r < repeat; r++) {
        /* the scalar specialised loop on lane 0's plant, then the lanes, alternating */
        Case one = cs;
        one.plant = plants[0];
        double *record = malloc(cells * sizeof(double));
        int scalar_rows;
        double start_cpu = clock_seconds(CLOCK_THREAD_CPUTIME_ID);
        run_closed_loop(&one, record, &scalar_rows);
        scalar_cpu[r] = clock_seconds(CLOCK_THREAD_CPUTIME_ID) - start_cpu;
        free(record);
        double start = clock_seconds(CLOCK_MONOTONIC);
        start_cpu = clock_seconds(CLOCK_THREAD_CPUTIME_ID);
        for (int l = 0; l < W; l++) {
            records[l] = malloc(cells * sizeof(double)); /* famsim allocates its records every run */
            if (!records[l]) fail("out of memory", NULL);
        }
        run_lanes(&cs, plants, &q, records, rows, statuses);
        cpu[r] = clock_seconds(CLOCK_THREAD_CPUTIME_ID) - start_cpu;
        wall[r] = clock_seconds(CLOCK_MONOTONIC) - start;
        if (r + 1 < repeat)
            for (int l = 0; l < W; l++) free(records[l]);
    }
    int identical = 0;
    double max_abs[4] = {0.0, 0.0, 0.0, 0.0};
    if (check) {
        static const int columns[4] = {R_CONTRACTION, R_VELOCITY, R_PRESSURE, R_COMMAND};
        double *record = malloc(cells * sizeof(double));
        for (int l = 0; l < W; l++) {
            Case one = cs;
            one.plant = plants[l];
            int scalar_rows, status = run_closed_loop(&one, record, &scalar_rows);
            int same = status == statuses[l] && scalar_rows == rows[l]
                       && memcmp(record, records[l], (size_t)scalar_rows * RECORD_COLUMNS * sizeof(double)) == 0;
            identical += same;
            for (int k = 0; k < scalar_rows && k < rows[l]; k++)
                for (int c = 0; c < 4; c++) {
                    double d = fabs(record[(size_t)k * RECORD_COLUMNS + columns[c]]
                                    - records[l][(size_t)k * RECORD_COLUMNS + columns[c]]);
                    if (d > max_abs[c]) max_abs[c] = d;
                }
        }
        free(record);
    }
    printf("{\"lanes\": %d, \"times_s\": [", W);
    for (int r = 0; r < repeat; r++) printf("%s%.9g", r ? ", " : "", wall[r]);
    printf("], \"cpu_s\": [");
    for (int r = 0; r < repeat; r++) printf("%s%.9g", r ? ", " : "", cpu[r]);
    printf("], \"scalar_cpu_s\": [");
    for (int r = 0; r < repeat; r++) printf("%s%.9g", r ? ", " : "", scalar_cpu[r]);
    printf("], \"statuses\": [");
    for (int l = 0; l < W; l++) printf("%s%d", l ? ", " : "", statuses[l]);
    printf("], \"rows\": [");
    for (int l = 0; l < W; l++) printf("%s%d", l ? ", " : "", rows[l]);
    printf("], \"identical\": %d, \"max_abs\": [%.3g, %.3g, %.3g, %.3g]}\n", identical, max_abs[0], max_abs[1],
           max_abs[2], max_abs[3]);
    return 0;
}
