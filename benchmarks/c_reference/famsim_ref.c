/*
 * A plain scalar C99 reference of famsim's closed loop on the slider rig (issue 17, part 4).
 *
 * The same model, law and rates as famsim's compiled runner
 * (famsim.closed_loop.run_closed_loop), written out by hand from famsim's sources so that
 * the benchmark can measure famsim against the machine's limit in the same run:
 *
 *   plant      famsim/plant.py (braid_state, muscle_force_at, chamber_volume_at, valve_gain,
 *              pressure_rate_coefficients_at, derivatives, muscle_limits, affine_form_sides),
 *              famsim/geometry.py, famsim/muscle/{stiffness,friction,braid}.py,
 *              famsim/fluid/{pneumatic,hydraulic}.py
 *   rig        famsim/rigs/slider.py (advance: RK4 with the valve's lag split off, the hard
 *              stop and the range check after every step)
 *   controller famsim/control/{controller,smc,base}.py (qSMC, PISMC and model-based SMC),
 *              famsim/signal.py (the estimator's filters, the sensors' quantization)
 *   reference  famsim/trajectory.py (the segment table, evaluated at every sample, as famsim does)
 *
 * Every expression keeps famsim's order of operations, so that the two agree to rounding
 * (IEEE double, no fused multiply-add: build with -ffp-contract=off). Models famsim has
 * but this reference does not (piecewise tube, Mullins softening, end effects, sensor noise,
 * faults) are refused with a message, never approximated.
 *
 * What famsim prepares outside its compiled loop is read from a case file written by
 * benchmarks/c_reference/c_reference.py: the compiled plant's numbers (famsim's parameter tree,
 * derived values included), the gain vector, the filter coefficients (scipy's Butterworth
 * design), the sensors, the segment table and the initial state (famsim's resting_state).
 *
 * Build: cc -std=c99 -O2 -ffp-contract=off -o famsim_ref famsim_ref.c -lm (the generic build);
 * -DSPECIALISED with the model codes (specialised) and -DRECIPROCALS (lean): see below.
 * Usage: famsim_ref CASE_FILE REPEAT [RECORD_OUT]
 *   runs the loop REPEAT times, prints {"times_s": [...], "cpu_s": [...], "status": n, "rows": n}
 *   on stdout (wall-clock and thread CPU seconds of each run) and, with
 *   RECORD_OUT, writes the last run's record ((samples + 1) x 15 doubles, famsim's columns).
 * Exit status: 0 on success, 2 on bad input.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define PI 3.141592653589793 /* math.pi */

/* ---- model codes (famsim/plant.py, famsim/muscle/friction.py) ----------------------------- */
enum { LINEAR_TUBE = 0, MOONEY_RIVLIN = 1, PIECEWISE = 2 };
enum { PNEUMATIC = 0, HYDRAULIC = 1 };
enum { LINEAR_VALVE = 0, ORIFICE_VALVE = 1, SERVO_VALVE = 2 };
enum { FRICTION_NONE = 0, FRICTION_SEED = 1, FRICTION_COULOMB = 2 };
enum { STATUS_SUCCESS = 0, STATUS_NON_FINITE = 1, STATUS_NEGATIVE_PRESSURE = 2, STATUS_BRAID_LIMIT = 3 };
enum { LAW_SMC = 0, LAW_QSMC = 1 };

#define MAX_DISTURBANCE 32
#define MAX_SEGMENTS 64
#define MAX_DELAY_SAMPLES 20 /* famsim.signal.MAX_DELAY_SAMPLES */

/* The compiled plant: famsim's mirror, read by name from the case file. */
typedef struct {
    double relaxed_length, relaxed_diameter, braid_length, turns;
    double dead_volume;
    int tube_model;
    double stiffness, c1, c2, c3, wall_thickness;
    int friction_model;
    double friction_coefficient, contact_points, contact_area, smoothing_velocity;
    int braid_deformation;
    double fiber_count, fiber_area, fiber_modulus;
    int fluid_kind;
    double supply_pressure, atmospheric_pressure, polytropic_index, gas_constant, temperature;
    double bulk_modulus, density, tank_pressure, air_fraction;
    int valve_model;
    double max_command, flow_gain, limit_band, area_gain, discharge_coefficient, laminar_pressure_drop;
    double lag_rate;
    double moving_mass, damping, environment_stiffness, environment_rest_contraction, gravity_force;
    double guide_friction, guide_breakaway, stribeck_velocity, stick_velocity; /* the stand's guide friction: refused unless 0 */
    int disturbance_count;
    double disturbance_times[MAX_DISTURBANCE], disturbance_tensions[MAX_DISTURBANCE];
    double contraction_stop;
    /* refused when set */
    double mullins_r;
    double c20; /* the tube's second-order (Yeoh) term: refused unless 0 */
    double flow_asymmetry, supply_droop, critical_pressure_ratio; /* the realistic stand's valve effects: refused unless 0 */
    int ends_model;
    /* parameter-only subexpressions, computed once by derive() (used by the specialised build) */
    double per_area, braid_stiffness, braid_volume_denominator, hoop_denominator_squared, rubber_volume;
    double diameter_denominator, sqrt_temperature, laminar_slope, relaxed_length_squared;
    /* reciprocals of the constant divisors (used by the RECIPROCALS build) */
    double inverse_braid_volume_denominator, inverse_diameter_denominator, inverse_relaxed_length_squared;
    double inverse_hoop_denominator_squared, inverse_braid_stiffness, inverse_moving_mass, inverse_sqrt_temperature;
    double inverse_limit_band, inverse_density, inverse_subsonic_band;
} Plant;

/* ---- model selection: read at run time, or fixed at compile time -------------------------
 * Built with -DSPECIALISED -DSPEC_TUBE=.. -DSPEC_FRICTION=.. -DSPEC_BRAID=.. -DSPEC_FLUID=..
 * -DSPEC_VALVE=.. -DSPEC_LAW=.., the model codes are constants: the compiler drops the
 * branches and the code of every model the case does not use (what issue 17 part 1 asks of
 * famsim's compiled plants), and the program refuses a case of another combination. The
 * arithmetic is the same either way (no -ffast-math: nothing is folded that IEEE rounding
 * would notice), so both builds give the same record. The specialised build also computes
 * the subexpressions that depend on parameters only (1 / (4 pi n^2), sqrt(T), the braid's
 * stiffness, ...) once per run instead of at every call, as a C programmer would: the same
 * expressions, so the same bits. DERIVED(p, field, expression) is that choice.
 *
 * Built with -DRECIPROCALS as well (the "lean" build), every division by a parameter-only
 * divisor (the mass, the valve's band, the braid's stiffness, sqrt(T), ...) becomes a
 * multiplication by its reciprocal, computed once: DIVIDE(x, p, inverse, divisor). That
 * rounds differently (within an ulp per operation), so the lean build agrees with famsim
 * to rounding, not bit for bit; it is what a C programmer after speed would write. */
#ifdef RECIPROCALS
#define DIVIDE(x, p, inverse, divisor) ((x) * (p)->inverse)
#else
#define DIVIDE(x, p, inverse, divisor) ((x) / (divisor))
#endif
#ifdef SPECIALISED
#define DERIVED(p, name, expression) ((p)->name)
#define TUBE_MODEL(p) SPEC_TUBE
#define FRICTION_MODEL(p) SPEC_FRICTION
#define BRAID_DEFORMATION(p) SPEC_BRAID
#define FLUID_KIND(p) SPEC_FLUID
#define VALVE_MODEL(p) SPEC_VALVE
#define LAW(cs) SPEC_LAW
#else
#define DERIVED(p, name, expression) (expression)
#define TUBE_MODEL(p) ((p)->tube_model)
#define FRICTION_MODEL(p) ((p)->friction_model)
#define BRAID_DEFORMATION(p) ((p)->braid_deformation)
#define FLUID_KIND(p) ((p)->fluid_kind)
#define VALVE_MODEL(p) ((p)->valve_model)
#define LAW(cs) ((cs)->law)
#endif

/* ---- small helpers with numba's semantics ------------------------------------------------- */
static double fmin2(double a, double b) { return a < b ? a : b; }
static double fmax2(double a, double b) { return a > b ? a : b; }
static double sq(double x) { return x * x; }           /* numba's x ** 2 */
static double cube(double x) { return x * (x * x); }   /* numba's x ** 3 */

/* ---- geometry (famsim/geometry.py) -------------------------------------------------------- */
#define PER_AREA(p) DERIVED(p, per_area, 1.0 / (4.0 * PI * (p)->turns * (p)->turns))
static double volume(double L, double b, const Plant *p) { return L * (b * b - L * L) * PER_AREA(p); }
static double volume_length_derivative(double L, double b, const Plant *p)
{
    return (b * b - 3.0 * L * L) * PER_AREA(p);
}
static double volume_braid_derivative(double L, double b, const Plant *p)
{
    return DIVIDE(b * L, p, inverse_braid_volume_denominator,
                  DERIVED(p, braid_volume_denominator, 2.0 * PI * p->turns * p->turns));
}
static double gaylord_area(double L, double b, const Plant *p) { return (3.0 * L * L - b * b) * PER_AREA(p); }
static double diameter(double L, double b, const Plant *p)
{
    return DIVIDE(sqrt(b * b - L * L), p, inverse_diameter_denominator,
                  DERIVED(p, diameter_denominator, p->turns * PI));
}
static double inverse_sqrt3;

/* ---- braid (famsim/muscle/braid.py) ------------------------------------------------------- */
static double braid_axial_stiffness(const Plant *p)
{
    return DERIVED(p, braid_stiffness,
                   2.0 * PI * p->turns * p->turns * p->fiber_count * p->fiber_modulus * p->fiber_area);
}

static void braid_state(double contraction, double pressure, const Plant *p, double *length, double *braid)
{
    *length = p->relaxed_length - contraction;
    *braid = p->braid_length;
    if (BRAID_DEFORMATION(p)) {
        double stiffness = braid_axial_stiffness(p);
        (void)stiffness; /* unused by the RECIPROCALS build */
        double load = fmax2(pressure, 0.0);
        double denominator = 1.0 - DIVIDE(p->braid_length * load * (*length), p, inverse_braid_stiffness, stiffness);
        *braid = denominator <= 0.0 ? INFINITY : p->braid_length / denominator;
    }
}

/* ---- tube (famsim/muscle/stiffness.py) ---------------------------------------------------- */
static double mooney_rivlin_force(double length, double braid, const Plant *p)
{
    double L0 = p->relaxed_length, D0 = p->relaxed_diameter;
    (void)L0; /* unused when DERIVED reads the precomputed values */
    (void)D0;
    double free_ = braid * braid - length * length;
    double inverse_length = 1.0 / length;
    double q = length / free_;
    double L0_squared = DERIVED(p, relaxed_length_squared, L0 * L0);
    double axial_squared = DIVIDE(length * length, p, inverse_relaxed_length_squared, L0_squared);
    double hoop_squared = DIVIDE(free_, p, inverse_hoop_denominator_squared,
                                 DERIVED(p, hoop_denominator_squared, sq(p->turns * PI * D0)));
    double radial_squared = 1.0 / (axial_squared * hoop_squared);
    double inverse_axial_squared = L0_squared * inverse_length * inverse_length;
    double inverse_hoop_squared = axial_squared * radial_squared;
    double radial_rate = q - inverse_length;
    double first_rate = 2.0 * (axial_squared * inverse_length - q * hoop_squared + radial_rate * radial_squared);
    double second_rate = -2.0 * (inverse_length * inverse_axial_squared - q * inverse_hoop_squared
                                 + radial_rate * axial_squared * hoop_squared);
    double rubber = DERIVED(p, rubber_volume, PI * D0 * p->wall_thickness * L0);
    return -rubber * (p->c1 * first_rate + p->c2 * second_rate);
}

static double tube_force(double contraction, double pressure, double length, double braid, const Plant *p)
{
    if (TUBE_MODEL(p) == LINEAR_TUBE) return p->stiffness * contraction;
    double constraint = p->c3 * pressure * PI * diameter(length, braid, p) * p->wall_thickness;
    return mooney_rivlin_force(length, braid, p) + constraint;
}

/* ---- force on the load (famsim/plant.py) -------------------------------------------------- */
static double muscle_force_at(double contraction, double velocity, double pressure, double length,
                              double braid, const Plant *p)
{
    double actuation = pressure * gaylord_area(length, braid, p);
    double friction = 0.0;
    if (FRICTION_MODEL(p) != FRICTION_NONE) {
        double sliding = velocity * (1.0 + length / sqrt(braid * braid - length * length));
        double normal = p->friction_coefficient * p->contact_points * p->contact_area * fmax2(pressure, 0.0);
        friction = FRICTION_MODEL(p) == FRICTION_SEED ? normal * sliding
                                                       : normal * tanh(sliding / p->smoothing_velocity);
    }
    return actuation - tube_force(contraction, pressure, length, braid, p) - p->damping * velocity - friction;
}

static double disturbance_tension(double time, const Plant *p)
{
    int count = p->disturbance_count;
    if (count == 0) return 0.0;
    const double *times = p->disturbance_times, *tensions = p->disturbance_tensions;
    if (time <= times[0]) return tensions[0];
    for (int index = 1; index < count; index++) {
        double end = times[index];
        if (time < end) {
            double start = times[index - 1], low = tensions[index - 1], high = tensions[index];
            return low + (time - start) / (end - start) * (high - low);
        }
    }
    return tensions[count - 1];
}

static double interaction_force(double time, double contraction, const Plant *p)
{
    double spring = p->environment_stiffness * (contraction - p->environment_rest_contraction);
    return spring + disturbance_tension(time, p);
}

static double net_force(double time, double contraction, double velocity, double pressure, const Plant *p)
{
    double length, braid;
    double external = p->gravity_force + interaction_force(time, contraction, p);
    braid_state(contraction, pressure, p, &length, &braid);
    return muscle_force_at(contraction, velocity, pressure, length, braid, p) - external;
}

static double stopped_acceleration(double contraction, double velocity, double force, const Plant *p)
{
    if (TUBE_MODEL(p) != PIECEWISE && contraction <= 0.0 && velocity <= 0.0 && force < 0.0) return 0.0;
    double stop = p->contraction_stop;
    if (stop > 0.0 && contraction >= stop && velocity >= 0.0 && force > 0.0) return 0.0;
    return DIVIDE(force, p, inverse_moving_mass, p->moving_mass);
}

/* ---- chamber and valve (famsim/plant.py, famsim/fluid) ------------------------------------ */
static void chamber_volume_at(double pressure, double length, double braid, const Plant *p, double *total,
                              double *per_contraction, double *per_pressure)
{
    double along_length = volume_length_derivative(length, braid, p);
    *total = volume(length, braid, p) + p->dead_volume;
    if (BRAID_DEFORMATION(p)) {
        double stiffness = braid_axial_stiffness(p);
        (void)stiffness; /* unused by the RECIPROCALS build */
        double braid_per_pressure = 0.0, braid_per_length = 0.0;
        if (!(pressure <= 0.0)) {
            double scale = DIVIDE(braid * braid, p, inverse_braid_stiffness, stiffness);
            braid_per_pressure = scale * length;
            braid_per_length = scale * pressure;
        }
        double along_braid = volume_braid_derivative(length, braid, p);
        *per_contraction = -(along_length + along_braid * braid_per_length);
        *per_pressure = along_braid * braid_per_pressure;
        return;
    }
    *per_contraction = -along_length;
    *per_pressure = 0.0;
}

#define CRITICAL_PRESSURE_RATIO 0.528
#define CHOKED_FLOW_CONSTANT 0.0404
#define SUBSONIC_FLOW_CONSTANT 0.156
#define HEAT_CAPACITY_RATIO 1.4
#define SUBSONIC_LINEAR_RATIO 0.995
static double edge_flow; /* famsim/fluid/pneumatic.py _EDGE_FLOW, computed the same way at start */

static double subsonic_shape(double ratio)
{
    double seventh = exp(log(ratio) * (1.0 / 7.0));
    double two_sevenths = seventh * seventh;
    return two_sevenths * two_sevenths * seventh * sqrt(1.0 - two_sevenths);
}

static double orifice_flow_function(double upstream, double downstream, const Plant *p)
{
    double direction = 1.0;
    if (downstream > upstream) {
        double swap = upstream;
        direction = -1.0;
        upstream = downstream;
        downstream = swap;
    }
    double scale = DIVIDE(direction * upstream, p, inverse_sqrt_temperature,
                          DERIVED(p, sqrt_temperature, sqrt(p->temperature)));
    double ratio = downstream / upstream;
    if (ratio <= CRITICAL_PRESSURE_RATIO) return CHOKED_FLOW_CONSTANT * scale;
    if (ratio <= SUBSONIC_LINEAR_RATIO) return SUBSONIC_FLOW_CONSTANT * scale * subsonic_shape(ratio);
    return DIVIDE(scale * edge_flow * (1.0 - ratio), p, inverse_subsonic_band, (1.0 - SUBSONIC_LINEAR_RATIO));
}

static double orifice_velocity(double drop, const Plant *p)
{
    double magnitude = fabs(drop);
    if (magnitude >= p->laminar_pressure_drop) return copysign(sqrt(DIVIDE(2.0 * magnitude, p, inverse_density, p->density)), drop);
    return drop * DERIVED(p, laminar_slope, sqrt(2.0 / (p->density * p->laminar_pressure_drop)));
}

static double valve_gain(double pressure, double side, const Plant *p)
{
    if (VALVE_MODEL(p) == LINEAR_VALVE) {
        double margin = side > 0.0 ? p->supply_pressure - pressure : pressure;
        double fraction = fmin2(fmax2(DIVIDE(margin, p, inverse_limit_band, p->limit_band), 0.0), 1.0);
        return p->flow_gain * fraction;
    }
    if (VALVE_MODEL(p) == ORIFICE_VALVE) {
        double chamber = pressure + p->atmospheric_pressure, flux;
        if (side > 0.0)
            flux = orifice_flow_function(p->supply_pressure + p->atmospheric_pressure, chamber, p);
        else
            flux = orifice_flow_function(chamber, p->atmospheric_pressure, p);
        return p->discharge_coefficient * p->area_gain * flux;
    }
    double drop = side > 0.0 ? p->supply_pressure - pressure : pressure - p->tank_pressure;
    return p->area_gain * p->discharge_coefficient * orifice_velocity(drop, p);
}

/* (drift [Pa/s], gain [Pa/(s V)]) with Pd = drift + gain u on one side of the valve */
static void pressure_rate_coefficients_at(double velocity, double pressure, double side, double length,
                                          double braid, const Plant *p, double *drift, double *gain)
{
    double total, per_contraction, per_pressure, per_flow;
    chamber_volume_at(pressure, length, braid, p, &total, &per_contraction, &per_pressure);
    if (FLUID_KIND(p) == PNEUMATIC) {
        double absolute = pressure + p->atmospheric_pressure, gamma = p->polytropic_index;
        double scale = gamma / (total + gamma * absolute * per_pressure);
        *drift = -scale * absolute * per_contraction * velocity;
        per_flow = scale * p->gas_constant * p->temperature;
    } else {
        double modulus = p->bulk_modulus;
        if (p->air_fraction > 0.0) {
            double absolute = fmax2(pressure + p->atmospheric_pressure, 1.0);
            double air = p->air_fraction * p->atmospheric_pressure / absolute;
            double liquid = 1.0 - p->air_fraction;
            modulus = p->bulk_modulus * (liquid + air) / (liquid + air * p->bulk_modulus / absolute);
        }
        double scale = modulus / total / (1.0 + modulus * per_pressure / total);
        *drift = -scale * per_contraction * velocity;
        per_flow = scale;
    }
    *gain = per_flow * valve_gain(pressure, side, p);
}

static double saturate_command(double command, const Plant *p)
{
    return fmin2(fmax2(command, -p->max_command), p->max_command);
}

/* famsim.plant.derivatives: (xd, xdd, Pd) for the valve's command */
static void derivatives(double time, double contraction, double velocity, double pressure, double command,
                        const Plant *p, double *rate_x, double *rate_v, double *rate_p)
{
    double length, braid, drift, gain;
    command = saturate_command(command, p);
    double side = command >= 0.0 ? 1.0 : -1.0;
    braid_state(contraction, pressure, p, &length, &braid);
    pressure_rate_coefficients_at(velocity, pressure, side, length, braid, p, &drift, &gain);
    double external = p->gravity_force + interaction_force(time, contraction, p);
    double force = muscle_force_at(contraction, velocity, pressure, length, braid, p) - external;
    *rate_x = velocity;
    *rate_v = stopped_acceleration(contraction, velocity, force, p);
    *rate_p = drift + gain * command;
}

static int muscle_limits(double contraction, double pressure, const Plant *p)
{
    double length, braid;
    if (pressure + p->atmospheric_pressure < 0.0) return STATUS_NEGATIVE_PRESSURE;
    braid_state(contraction, pressure, p, &length, &braid);
    if (!isfinite(braid)) return STATUS_NON_FINITE;
    if (length <= braid * inverse_sqrt3) return STATUS_BRAID_LIMIT;
    return STATUS_SUCCESS;
}

/* ---- the rig: famsim.rigs.slider.advance with RK4 ----------------------------------------- */
static void enforce_stop(double *z, const Plant *p)
{
    if (TUBE_MODEL(p) != PIECEWISE && z[0] < 0.0) {
        z[0] = 0.0;
        if (z[1] < 0.0) z[1] = 0.0;
    }
    double stop = p->contraction_stop;
    if (stop > 0.0 && z[0] > stop) {
        z[0] = stop;
        if (z[1] > 0.0) z[1] = 0.0;
    }
}

static int check_state(const double *z, const Plant *p)
{
    for (int i = 0; i < 4; i++)
        if (!isfinite(z[i])) return STATUS_NON_FINITE;
    return muscle_limits(z[0], z[2], p);
}

/* RK4 steps under a held command; the valve's lag advanced exactly at the start of each
 * step (famsim's splitting). Returns the status; *taken the steps done. */
static int advance(double time, double command, double lag_rate, const Plant *p, double dt, int steps,
                   double *state, int *taken)
{
    const double b0 = 1.0 / 6.0, b1 = 1.0 / 3.0, b2 = 1.0 / 3.0, b3 = 1.0 / 6.0;
    double decay = lag_rate > 0.0 ? exp(-lag_rate * dt) : 0.0;
    double x = state[0], v = state[1], P = state[2], valve = state[3];
    for (int step = 0; step < steps; step++) {
        double start = time + step * dt;
        double kx1, kv1, kp1, kx2, kv2, kp2, kx3, kv3, kp3, kx4, kv4, kp4;
        valve = command + decay * (valve - command);
        derivatives(start, x, v, P, valve, p, &kx1, &kv1, &kp1);
        derivatives(start + 0.5 * dt, x + dt * (0.5 * kx1), v + dt * (0.5 * kv1), P + dt * (0.5 * kp1), valve, p,
                    &kx2, &kv2, &kp2);
        derivatives(start + 0.5 * dt, x + dt * (0.5 * kx2), v + dt * (0.5 * kv2), P + dt * (0.5 * kp2), valve, p,
                    &kx3, &kv3, &kp3);
        derivatives(start + 1.0 * dt, x + dt * kx3, v + dt * kv3, P + dt * kp3, valve, p, &kx4, &kv4, &kp4);
        state[0] = x + dt * (b0 * kx1 + b1 * kx2 + b2 * kx3 + b3 * kx4);
        state[1] = v + dt * (b0 * kv1 + b1 * kv2 + b2 * kv3 + b3 * kv4);
        state[2] = P + dt * (b0 * kp1 + b1 * kp2 + b2 * kp3 + b3 * kp4);
        state[3] = valve;
        enforce_stop(state, p);
        int status = check_state(state, p);
        if (status != 0) {
            *taken = step + 1;
            return status;
        }
        x = state[0];
        v = state[1];
        P = state[2];
    }
    *taken = steps;
    return 0;
}

/* ---- the model's affine form (famsim.plant.affine_form_sides) ----------------------------- */
/* dF/dxd, analytic as famsim.plant._velocity_partial: -c - F_f'(v_rel) dv_rel/dxd */
static double velocity_partial(double x, double v, double P, const Plant *p)
{
    double damping = p->damping;
    if (FRICTION_MODEL(p) == FRICTION_NONE) return -damping;
    double length, braid;
    braid_state(x, P, p, &length, &braid);
    double per_velocity = 1.0 * (1.0 + length / sqrt(braid * braid - length * length));
    double normal = p->friction_coefficient * p->contact_points * p->contact_area * fmax2(P, 0.0);
    double slope;
    if (FRICTION_MODEL(p) == FRICTION_SEED) {
        slope = normal * 1.0;
    } else {
        double smoothing = p->smoothing_velocity;
        double ratio = tanh(v * per_velocity / smoothing);
        slope = normal * (1.0 - ratio * ratio) / smoothing;
    }
    return -damping - slope * per_velocity;
}

static void affine_form_sides(double time, double x, double v, double accel, double P, const Plant *p,
                              double *f, double *g_fill, double *g_vent)
{
    const double relative = 1e-6, time_step = 1e-7;
    double scale_x = relative * p->relaxed_length;
    double scale_p = relative * fmax2(fabs(p->supply_pressure), p->atmospheric_pressure);
    double d_time = 0.0, length, braid, drift, gain_fill, gain_vent, unused;
    if (p->disturbance_count > 0)
        d_time = (net_force(time + time_step, x, v, P, p) - net_force(time - time_step, x, v, P, p))
                 / (2.0 * time_step);
    double d_contraction = (net_force(time, x + scale_x, v, P, p) - net_force(time, x - scale_x, v, P, p))
                           / (2.0 * scale_x);
    double d_velocity = velocity_partial(x, v, P, p);
    double d_pressure = (net_force(time, x, v, P + scale_p, p) - net_force(time, x, v, P - scale_p, p))
                        / (2.0 * scale_p);
    braid_state(x, P, p, &length, &braid);
    pressure_rate_coefficients_at(v, P, 1.0, length, braid, p, &drift, &gain_fill);
    pressure_rate_coefficients_at(v, P, -1.0, length, braid, p, &unused, &gain_vent);
    double per_volt = d_pressure / p->moving_mass;
    *f = (d_time + d_contraction * v + d_velocity * accel + d_pressure * drift) / p->moving_mass;
    *g_fill = per_volt * gain_fill;
    *g_vent = per_volt * gain_vent;
}

/* ---- estimator and law (famsim/signal.py, famsim/control) --------------------------------- */
enum { LAMBDA = 0, EXPONENT, ETA, PHI, KP, KI, KD, DERIVATIVE_POLE, VIRTUAL_MASS, VIRTUAL_DAMPING,
       VIRTUAL_STIFFNESS, DESIRED_FORCE, REACHING, MAX_COMMAND, SURFACE_RATE, GAIN_SLOTS };
#define FILTERS 6
#define COEFFICIENTS (FILTERS * 7)
enum { POSITION_FILTER = 0, VELOCITY_FILTER, ACCELERATION_FILTER, OBSERVER_VELOCITY_FILTER,
       OBSERVER_ACCELERATION_FILTER, FORCE_RATE_FILTER };
#define PREVIOUS_POSITION (FILTERS * 3)
#define PREVIOUS_VELOCITY (PREVIOUS_POSITION + 1)
#define PREVIOUS_FORCE (PREVIOUS_POSITION + 2)
#define ESTIMATOR_STATE (PREVIOUS_POSITION + 3)
#define INTEGRAL_ERROR ESTIMATOR_STATE
#define INTEGRAL_SURFACE (ESTIMATOR_STATE + 1)
#define PREVIOUS_COMMAND (ESTIMATOR_STATE + 4)
#define CONTROLLER_STATE (ESTIMATOR_STATE + 5)

static double filter_step(const double *coefficients, int block, double *state, double value)
{
    const double *c = coefficients + 7 * block;
    double *s = state + 3 * block;
    if (c[1] == 0.0 && c[4] == 0.0) return c[0] * value;
    double output = c[0] * value + s[0];
    s[0] = c[1] * value - c[4] * output + s[1];
    s[1] = c[2] * value - c[5] * output + s[2];
    s[2] = c[3] * value - c[6] * output;
    return output;
}

static void filter_settle(const double *coefficients, int block, double *state, double value)
{
    const double *c = coefficients + 7 * block;
    double *s = state + 3 * block;
    double gain = (c[0] + c[1] + c[2] + c[3]) / (1.0 + c[4] + c[5] + c[6]);
    double output = gain * value;
    s[2] = c[3] * value - c[6] * output;
    s[1] = c[2] * value - c[5] * output + s[2];
    s[0] = c[1] * value - c[4] * output + s[1];
}

static double quantize(double value, double resolution)
{
    if (resolution <= 0.0) return value;
    return resolution * floor(value / resolution + 0.5);
}

static double reaching_term(double surface, const double *gains)
{
    double layer = fmin2(1.0, fmax2(-1.0, surface / gains[PHI]));
    if ((int)gains[REACHING] == 1) return gains[ETA] * layer;
    return gains[ETA] * fabs(surface) * layer;
}

static void integrate_unless_winding_up(double *state, int slot, double value, double period, const double *gains)
{
    double previous = state[PREVIOUS_COMMAND];
    if (fabs(previous) >= gains[MAX_COMMAND] && value * previous < 0.0) return;
    state[slot] += value * period;
}

/* One sample of the controller (famsim.control.controller.controller_step, stand estimator):
 * returns the saturated command, *surface the law's surface. */
static double controller_step(int law, const double *gains, const double *coefficients, double *state,
                              double time, double position_in, double pressure, double tension,
                              const double reference[4], double period, const Plant *model, double *surface)
{
    double position = filter_step(coefficients, POSITION_FILTER, state, position_in);
    double velocity = filter_step(coefficients, VELOCITY_FILTER, state, (position - state[PREVIOUS_POSITION]) / period);
    double accel = filter_step(coefficients, ACCELERATION_FILTER, state, (velocity - state[PREVIOUS_VELOCITY]) / period);
    double observed_velocity = filter_step(coefficients, OBSERVER_VELOCITY_FILTER, state, velocity);
    double observed_accel = filter_step(coefficients, OBSERVER_ACCELERATION_FILTER, state, accel);
    filter_step(coefficients, FORCE_RATE_FILTER, state, (tension - state[PREVIOUS_FORCE]) / period);
    state[PREVIOUS_POSITION] = position;
    state[PREVIOUS_VELOCITY] = velocity;
    state[PREVIOUS_FORCE] = tension;

    double error = position - reference[0];
    double error_rate = velocity - reference[1];
    double error_accel = accel - reference[2];
    double rate = gains[SURFACE_RATE];
    integrate_unless_winding_up(state, INTEGRAL_ERROR, error, period, gains);
    double s = error_accel + 3.0 * rate * error_rate + 3.0 * sq(rate) * error + cube(rate) * state[INTEGRAL_ERROR];
    double core = reference[3] - 3.0 * rate * error_accel - 3.0 * sq(rate) * error_rate - cube(rate) * error
                  - reaching_term(s, gains);
    double command;
    if (law == LAW_QSMC) {
        if (gains[KI] != 0.0) {
            integrate_unless_winding_up(state, INTEGRAL_SURFACE, s, period, gains);
            core -= gains[KI] * state[INTEGRAL_SURFACE];
        }
        command = gains[KP] * core;
    } else { /* model-based SMC: u = Kp (core - f) / g on the side of the demand */
        double f, g_fill, g_vent;
        affine_form_sides(time, position, observed_velocity, observed_accel, pressure, model, &f, &g_fill, &g_vent);
        double demand = core - f;
        double g = demand >= 0.0 ? g_fill : g_vent;
        if (g <= 0.0 || !isfinite(g))
            command = copysign(1e30, demand);
        else
            command = gains[KP] * demand / g;
    }
    if (!isfinite(command))
        command = 0.0;
    else
        command = fmin2(gains[MAX_COMMAND], fmax2(-gains[MAX_COMMAND], command));
    state[PREVIOUS_COMMAND] = command;
    *surface = s;
    return command;
}

/* ---- the reference (famsim/trajectory.py) ------------------------------------------------- */
enum { SEG_START = 0, SEG_END, SEG_KIND, SEG_FIRST, SEG_SECOND, SEG_THIRD, SEG_FOURTH };
enum { HOLD = 0, TRANSITION = 1, SINE = 2 };

static void segment_value(const double *row, double time, double out[4])
{
    int kind = (int)row[SEG_KIND];
    if (kind == TRANSITION) {
        double duration = row[SEG_END] - row[SEG_START];
        double tau = fmin2(fmax2((time - row[SEG_START]) / duration, 0.0), 1.0);
        double t2 = tau * tau, t3 = t2 * tau, t4 = t3 * tau;
        double shape = t4 * (35.0 - 84.0 * tau + 70.0 * t2 - 20.0 * t3);
        double slope = t3 * (140.0 - 420.0 * tau + 420.0 * t2 - 140.0 * t3);
        double curvature = t2 * (420.0 - 1680.0 * tau + 2100.0 * t2 - 840.0 * t3);
        double jerk = tau * (840.0 - 5040.0 * tau + 8400.0 * t2 - 4200.0 * t3);
        double rise = row[SEG_SECOND] - row[SEG_FIRST];
        out[0] = row[SEG_FIRST] + rise * shape;
        out[1] = rise * slope / duration;
        out[2] = rise * curvature / sq(duration);
        out[3] = rise * jerk / cube(duration);
        return;
    }
    if (kind == SINE) {
        double omega = 2.0 * PI * row[SEG_THIRD];
        double angle = omega * (fmin2(time, row[SEG_END]) - row[SEG_START]) + row[SEG_FOURTH];
        double amplitude = row[SEG_SECOND];
        out[0] = row[SEG_FIRST] + amplitude * sin(angle);
        if (time > row[SEG_END]) {
            out[1] = out[2] = out[3] = 0.0;
            return;
        }
        out[1] = amplitude * omega * cos(angle);
        out[2] = -amplitude * sq(omega) * sin(angle);
        out[3] = -amplitude * cube(omega) * cos(angle);
        return;
    }
    out[0] = row[SEG_FIRST];
    out[1] = out[2] = out[3] = 0.0;
}

static void reference_at(const double *segments, int count, double time, double out[4])
{
    for (int index = 0; index < count; index++)
        if (time < segments[7 * index + SEG_END]) {
            segment_value(segments + 7 * index, time, out);
            return;
        }
    segment_value(segments + 7 * (count - 1), time, out);
}

/* ---- the case and the loop ---------------------------------------------------------------- */
typedef struct {
    Plant plant, model;
    int law, samples, steps, segment_count, delay; /* delay: samples of computational delay */
    double dt, gains[GAIN_SLOTS], coefficients[COEFFICIENTS], z0[4];
    double position_resolution, pressure_resolution, force_resolution;
    double segments[7 * MAX_SEGMENTS];
} Case;

enum { R_TIME = 0, R_CONTRACTION, R_VELOCITY, R_PRESSURE, R_COMMAND, R_DESIRED, R_DESIRED_VELOCITY,
       R_DESIRED_ACCELERATION, R_DESIRED_JERK, R_MEASURED_POSITION, R_MEASURED_PRESSURE, R_MEASURED_TENSION,
       R_SURFACE, R_TENSION, R_VALVE, RECORD_COLUMNS };

/* famsim.closed_loop.run_closed_loop without faults; returns the status, *rows the rows written */
static int run_closed_loop(const Case *cs, double *record, int *rows)
{
    const Plant *p = &cs->plant;
    double z[4], state[CONTROLLER_STATE], reference[4];
    double sample_period = cs->steps * cs->dt;
    /* famsim.signal.delayed_command: the law's commands waiting out the delay, 0 V at the start */
    double history[MAX_DELAY_SAMPLES > 0 ? MAX_DELAY_SAMPLES : 1] = {0.0};
    int samples = cs->samples;
    for (int i = 0; i < 4; i++) z[i] = cs->z0[i];
    for (int i = 0; i < (samples + 1) * RECORD_COLUMNS; i++) record[i] = NAN;
    enforce_stop(z, p);
    double tension = interaction_force(0.0, z[0], p);
    for (int i = 0; i < CONTROLLER_STATE; i++) state[i] = 0.0;
    double settled_position = quantize(z[0], cs->position_resolution);
    double settled_tension = quantize(tension, cs->force_resolution);
    filter_settle(cs->coefficients, POSITION_FILTER, state, settled_position);
    for (int block = 1; block < FILTERS; block++) filter_settle(cs->coefficients, block, state, 0.0);
    state[PREVIOUS_POSITION] = settled_position;
    state[PREVIOUS_VELOCITY] = 0.0;
    state[PREVIOUS_FORCE] = settled_tension;
    int status = check_state(z, p);
    *rows = 0;
    if (status != 0) return status;
    for (int k = 0; k <= samples; k++) {
        double time = k * sample_period, surface;
        reference_at(cs->segments, cs->segment_count, time, reference);
        tension = interaction_force(time, z[0], p);
        double measured_position = quantize(z[0], cs->position_resolution);
        double measured_pressure = quantize(z[2], cs->pressure_resolution);
        double measured_tension = quantize(tension, cs->force_resolution);
        double command = controller_step(LAW(cs), cs->gains, cs->coefficients, state, time, measured_position,
                                         measured_pressure, measured_tension, reference, sample_period,
                                         &cs->model, &surface);
        double applied = command;
        if (cs->delay > 0) {
            int slot = k % cs->delay;
            applied = history[slot];
            history[slot] = command;
        }
        double *out = record + (size_t)k * RECORD_COLUMNS;
        out[R_TIME] = time;
        out[R_CONTRACTION] = z[0];
        out[R_VELOCITY] = z[1];
        out[R_PRESSURE] = z[2];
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
        out[R_VALVE] = z[3];
        *rows = k + 1;
        if (k == samples) break;
        int taken;
        status = advance(time, applied, p->lag_rate, p, cs->dt, cs->steps, z, &taken);
        if (status != 0) return status;
    }
    return 0;
}

/* ---- reading the case file: "key value ..." lines ----------------------------------------- */
static void fail(const char *message, const char *detail)
{
    fprintf(stderr, "famsim_ref: %s%s\n", message, detail ? detail : "");
    exit(2);
}

typedef struct {
    const char *key;
    size_t offset;
    char kind; /* 'd' double, 'i' int */
} Field;

#define D(name, member) {name, offsetof(Plant, member), 'd'}
#define I(name, member) {name, offsetof(Plant, member), 'i'}
static const Field PLANT_FIELDS[] = {
    D("geometry.relaxed_length", relaxed_length), D("geometry.relaxed_diameter", relaxed_diameter),
    D("geometry.braid_length", braid_length), D("geometry.turns", turns), D("dead_volume", dead_volume),
    I("tube.model", tube_model), D("tube.stiffness", stiffness), D("tube.c1", c1), D("tube.c2", c2),
    D("tube.c3", c3), D("tube.wall_thickness", wall_thickness), I("friction.model", friction_model),
    D("friction.coefficient", friction_coefficient), D("friction.contact_points", contact_points),
    D("friction.contact_area", contact_area), D("friction.smoothing_velocity", smoothing_velocity),
    I("braid.deformation", braid_deformation), D("braid.fiber_count", fiber_count),
    D("braid.fiber_area", fiber_area), D("braid.fiber_modulus", fiber_modulus), I("fluid.kind", fluid_kind),
    D("fluid.supply_pressure", supply_pressure), D("fluid.atmospheric_pressure", atmospheric_pressure),
    D("fluid.polytropic_index", polytropic_index), D("fluid.gas_constant", gas_constant),
    D("fluid.temperature", temperature), D("fluid.bulk_modulus", bulk_modulus), D("fluid.density", density),
    D("fluid.tank_pressure", tank_pressure), D("fluid.air_fraction", air_fraction), I("valve.model", valve_model),
    D("valve.max_command", max_command), D("valve.flow_gain", flow_gain), D("valve.limit_band", limit_band),
    D("valve.area_gain", area_gain), D("valve.discharge_coefficient", discharge_coefficient),
    D("valve.laminar_pressure_drop", laminar_pressure_drop), D("valve.lag_rate", lag_rate),
    D("load.moving_mass", moving_mass), D("load.damping", damping),
    D("load.environment_stiffness", environment_stiffness),
    D("load.environment_rest_contraction", environment_rest_contraction), D("load.gravity_force", gravity_force),
    D("load.guide_friction", guide_friction), D("load.guide_breakaway", guide_breakaway),
    D("load.stribeck_velocity", stribeck_velocity), D("load.stick_velocity", stick_velocity),
    I("load.disturbance_times_count", disturbance_count), D("contraction_stop", contraction_stop),
    D("mullins.r", mullins_r), I("ends.model", ends_model), D("tube.c20", c20),
    D("valve.flow_asymmetry", flow_asymmetry), D("valve.supply_droop", supply_droop),
    D("valve.critical_pressure_ratio", critical_pressure_ratio),
};
#define PLANT_FIELD_COUNT (sizeof(PLANT_FIELDS) / sizeof(PLANT_FIELDS[0]))

/* Fields of famsim's mirror this reference reads no further: derived into fields above
 * (braid angle, valve area and bandwidth, mounting), not in the right-hand side (rated
 * pressure), or of models it refuses (piecewise tube, Mullins, end effects). Any other
 * unknown field is refused, so that a field famsim adds cannot be silently ignored. */
static const char *IGNORED_FIELDS[] = {
    "geometry.relaxed_braid_angle", "tube.extension_stiffness", "tube.extension_damping",
    "fluid.rated_pressure", "valve.max_area", "valve.bandwidth", "load.mounting",
    "load.disturbance_tensions_count", "mullins.m", "mullins.beta", "mullins.prior_contraction",
    "ends.factor", "ends.deficit", "ends.decay",
};
#define IGNORED_FIELD_COUNT (sizeof(IGNORED_FIELDS) / sizeof(IGNORED_FIELDS[0]))

static double read_number(FILE *file, const char *key)
{
    double value;
    if (fscanf(file, "%lf", &value) != 1) fail("expected a number after ", key);
    return value;
}

static void read_numbers(FILE *file, const char *key, double *out, int count)
{
    for (int i = 0; i < count; i++) out[i] = read_number(file, key);
}

/* "plant.<field>" or "model.<field>"; returns 1 when the key was a plant field */
static int read_plant_field(FILE *file, const char *key, Case *cs, unsigned char seen[2][64])
{
    Plant *target;
    int which;
    if (strncmp(key, "plant.", 6) == 0) {
        target = &cs->plant;
        which = 0;
    } else if (strncmp(key, "model.", 6) == 0) {
        target = &cs->model;
        which = 1;
    } else
        return 0;
    const char *name = key + 6;
    if (strcmp(name, "load.disturbance_times") == 0 || strcmp(name, "load.disturbance_tensions") == 0) {
        double *array = strcmp(name, "load.disturbance_times") == 0 ? target->disturbance_times
                                                                      : target->disturbance_tensions;
        int count = (int)read_number(file, key);
        if (count > MAX_DISTURBANCE) fail("too many disturbance points in ", key);
        read_numbers(file, key, array, count);
        return 1;
    }
    for (size_t i = 0; i < PLANT_FIELD_COUNT; i++)
        if (strcmp(name, PLANT_FIELDS[i].key) == 0) {
            double value = read_number(file, key);
            char *base = (char *)target + PLANT_FIELDS[i].offset;
            if (PLANT_FIELDS[i].kind == 'd')
                *(double *)base = value;
            else
                *(int *)base = (int)value;
            seen[which][i] = 1;
            return 1;
        }
    for (size_t i = 0; i < IGNORED_FIELD_COUNT; i++)
        if (strcmp(name, IGNORED_FIELDS[i]) == 0) {
            read_number(file, key);
            return 1;
        }
    fail("unknown plant field (add it to the reference) ", key);
    return 0;
}

static void derive(Plant *p)
{
    p->per_area = 1.0 / (4.0 * PI * p->turns * p->turns);
    p->braid_stiffness = 2.0 * PI * p->turns * p->turns * p->fiber_count * p->fiber_modulus * p->fiber_area;
    p->braid_volume_denominator = 2.0 * PI * p->turns * p->turns;
    p->hoop_denominator_squared = sq(p->turns * PI * p->relaxed_diameter);
    p->rubber_volume = PI * p->relaxed_diameter * p->wall_thickness * p->relaxed_length;
    p->diameter_denominator = p->turns * PI;
    p->sqrt_temperature = sqrt(p->temperature);
    p->laminar_slope = sqrt(2.0 / (p->density * p->laminar_pressure_drop));
    p->relaxed_length_squared = p->relaxed_length * p->relaxed_length;
    p->inverse_braid_volume_denominator = 1.0 / p->braid_volume_denominator;
    p->inverse_diameter_denominator = 1.0 / p->diameter_denominator;
    p->inverse_relaxed_length_squared = 1.0 / p->relaxed_length_squared;
    p->inverse_hoop_denominator_squared = 1.0 / p->hoop_denominator_squared;
    p->inverse_braid_stiffness = 1.0 / p->braid_stiffness;
    p->inverse_moving_mass = 1.0 / p->moving_mass;
    p->inverse_sqrt_temperature = 1.0 / p->sqrt_temperature;
    p->inverse_limit_band = 1.0 / p->limit_band;
    p->inverse_density = 1.0 / p->density;
    p->inverse_subsonic_band = 1.0 / (1.0 - SUBSONIC_LINEAR_RATIO);
}

static void check_supported(const Plant *p, const char *which)
{
#ifdef SPECIALISED
    if (p->tube_model != SPEC_TUBE || p->friction_model != SPEC_FRICTION || p->braid_deformation != SPEC_BRAID
        || p->fluid_kind != SPEC_FLUID || p->valve_model != SPEC_VALVE)
        fail("this build is specialised for other models than the case's: ", which);
#endif
    if (p->tube_model == PIECEWISE) fail("the piecewise tube is not in this reference: ", which);
    if (p->mullins_r > 0.0) fail("Mullins softening is not in this reference: ", which);
    if (p->ends_model != 0) fail("end effects are not in this reference: ", which);
    if (p->c20 != 0.0) fail("the tube's second-order (Yeoh) term is not in this reference: ", which);
    if (p->flow_asymmetry != 0.0 || p->supply_droop != 0.0 || p->critical_pressure_ratio != 0.0)
        fail("the valve's fill/vent asymmetry, supply droop and own critical pressure ratio are not in this "
             "reference: ", which);
    if (p->guide_friction != 0.0 || p->guide_breakaway != 0.0)
        fail("the stand's guide friction is not in this reference: ", which);
}

static void read_case(const char *path, Case *cs)
{
    unsigned char seen[2][64] = {{0}};
    char key[128];
    int have_model = 0;
    FILE *file = fopen(path, "r");
    if (!file) fail("cannot open the case file ", path);
    memset(cs, 0, sizeof(*cs));
    while (fscanf(file, "%127s", key) == 1) {
        if (strncmp(key, "model.", 6) == 0) have_model = 1;
        if (read_plant_field(file, key, cs, seen)) continue;
        if (strcmp(key, "law") == 0)
            cs->law = (int)read_number(file, key);
        else if (strcmp(key, "samples") == 0)
            cs->samples = (int)read_number(file, key);
        else if (strcmp(key, "steps") == 0)
            cs->steps = (int)read_number(file, key);
        else if (strcmp(key, "dt") == 0)
            cs->dt = read_number(file, key);
        else if (strcmp(key, "gains") == 0)
            read_numbers(file, key, cs->gains, GAIN_SLOTS);
        else if (strcmp(key, "coefficients") == 0)
            read_numbers(file, key, cs->coefficients, COEFFICIENTS);
        else if (strcmp(key, "z0") == 0)
            read_numbers(file, key, cs->z0, 4);
        else if (strcmp(key, "sensors") == 0) {
            double sensors[11];
            read_numbers(file, key, sensors, 11);
            if (sensors[1] != 0.0 || sensors[3] != 0.0 || sensors[5] != 0.0)
                fail("sensor noise is not in this reference", NULL);
            if (sensors[7] != 0.0 || sensors[8] != 0.0 || sensors[9] != 0.0 || sensors[10] != 0.0)
                fail("the DAC step, valve dead band, hysteresis and timing jitter are not in this reference", NULL);
            cs->position_resolution = sensors[0];
            cs->pressure_resolution = sensors[2];
            cs->force_resolution = sensors[4];
            cs->delay = (int)sensors[6];
            if (cs->delay < 0 || cs->delay > MAX_DELAY_SAMPLES || (double)cs->delay != sensors[6])
                fail("the computational delay must be a whole number of samples from 0 to 20", NULL);
        } else if (strcmp(key, "segments") == 0) {
            cs->segment_count = (int)read_number(file, key);
            if (cs->segment_count < 1 || cs->segment_count > MAX_SEGMENTS) fail("bad segment count", NULL);
            read_numbers(file, key, cs->segments, 7 * cs->segment_count);
        } else
            fail("unknown key ", key);
    }
    fclose(file);
    for (size_t i = 0; i < PLANT_FIELD_COUNT; i++) {
        if (!seen[0][i]) fail("the case file misses plant.", PLANT_FIELDS[i].key);
        if (have_model && !seen[1][i]) fail("the case file misses model.", PLANT_FIELDS[i].key);
    }
    if (cs->law != LAW_QSMC && cs->law != LAW_SMC) fail("only the qSMC/PISMC and SMC laws are in this reference", NULL);
#ifdef SPECIALISED
    if (cs->law != SPEC_LAW) fail("this build is specialised for another law than the case's", NULL);
#endif
    if (cs->law == LAW_SMC && !have_model) fail("the SMC law needs model.* fields", NULL);
    if (cs->samples < 1 || cs->steps < 1 || !(cs->dt > 0.0)) fail("samples, steps and dt must be positive", NULL);
    derive(&cs->plant);
    derive(&cs->model);
    check_supported(&cs->plant, "plant");
    if (have_model) check_supported(&cs->model, "model");
}

static double clock_seconds(clockid_t which)
{
    struct timespec t;
    clock_gettime(which, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

int main(int argc, char **argv)
{
    static Case cs;
    if (argc < 3) fail("usage: famsim_ref CASE_FILE REPEAT [RECORD_OUT]", NULL);
    inverse_sqrt3 = 1.0 / sqrt(3.0);
    edge_flow = SUBSONIC_FLOW_CONSTANT * pow(SUBSONIC_LINEAR_RATIO, 1.0 / HEAT_CAPACITY_RATIO)
                * sqrt(1.0 - pow(SUBSONIC_LINEAR_RATIO, (HEAT_CAPACITY_RATIO - 1.0) / HEAT_CAPACITY_RATIO));
    read_case(argv[1], &cs);
    int repeat = atoi(argv[2]);
    if (repeat < 1) fail("REPEAT must be at least 1", NULL);
    size_t cells = (size_t)(cs.samples + 1) * RECORD_COLUMNS;
    double *record = NULL;
    int status = 0, rows = 0;
    double *wall = malloc(repeat * sizeof(double)), *cpu = malloc(repeat * sizeof(double));
    if (!wall || !cpu) fail("out of memory", NULL);
    for (int r = 0; r < repeat; r++) {
        double start = clock_seconds(CLOCK_MONOTONIC), start_cpu = clock_seconds(CLOCK_THREAD_CPUTIME_ID);
        record = malloc(cells * sizeof(double)); /* famsim allocates its record every run */
        if (!record) fail("out of memory", NULL);
        status = run_closed_loop(&cs, record, &rows);
        cpu[r] = clock_seconds(CLOCK_THREAD_CPUTIME_ID) - start_cpu;
        wall[r] = clock_seconds(CLOCK_MONOTONIC) - start;
        if (r + 1 < repeat) free(record);
    }
    printf("{\"times_s\": [");
    for (int r = 0; r < repeat; r++) printf("%s%.9g", r ? ", " : "", wall[r]);
    printf("], \"cpu_s\": [");
    for (int r = 0; r < repeat; r++) printf("%s%.9g", r ? ", " : "", cpu[r]);
    printf("], \"status\": %d, \"rows\": %d}\n", status, rows);
    free(wall);
    free(cpu);
    if (argc > 3) {
        FILE *out = fopen(argv[3], "wb");
        if (!out || fwrite(record, sizeof(double), cells, out) != cells) fail("cannot write ", argv[3]);
        fclose(out);
    }
    free(record);
    return 0;
}
