/*
 * factory.c - a robot file's factory configuration as a parameter set, and
 * seeding the parameter store (docs/robots.md §4).
 */
#include "factory.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

#include "nvm.h"

/* The parameters a robot file configures: index, name, scale (from the DBC, via
 * the generated table), the robot_fw_t field that holds its physical value, and
 * the robot-file key that sets it (docs/robots.md §2). */
typedef struct {
    param_index_t index;
    const char *name;
    int64_t scale_num, scale_den;
    size_t offset;
    const char *section, *key;
} seeded_t;

#define SEEDED(NAME, name, field, section, key) \
    { PARAM_##NAME, name, PARAM_##NAME##_SCALE_NUM, PARAM_##NAME##_SCALE_DEN, offsetof(robot_fw_t, field), \
      section, key }
static const seeded_t seeded[] = { /* current_limit is [6]: factory_print_json */
    SEEDED(WHEEL_RADIUS, "wheel_radius", wheel_radius_m, "wheel", "radius_m"),
    SEEDED(WHEEL_SEPARATION, "wheel_separation", wheel_separation_m, "body", "wheel_separation_m"),
    SEEDED(ENCODER_CPR, "encoder_cpr", encoder_cpr, "encoder", "counts_per_motor_rev"),
    SEEDED(GEAR_RATIO, "gear_ratio", gear_ratio, "motor", "gear_ratio"),
    SEEDED(MOTOR_RESISTANCE, "motor_resistance", motor_resistance_ohm, "motor", "resistance_ohm"),
    SEEDED(MOTOR_BACK_EMF, "motor_back_emf", motor_back_emf_v_s_per_rad, "motor", "back_emf_v_s_per_rad"),
    SEEDED(CURRENT_LIMIT, "current_limit", current_limit_a, "firmware", "current_limit_a"),
    SEEDED(UNDERVOLTAGE_TRIP, "undervoltage_trip", undervoltage_trip_v, "firmware", "undervoltage_trip_v"),
    SEEDED(CONTROL_BANDWIDTH, "control_bandwidth", control_bandwidth_hz, "firmware", "control_bandwidth_hz"),
    /* the gains go together (docs/robots.md §3): the key names its partner */
    SEEDED(SPEED_KP, "speed_kp", speed_kp_v_per_rad_s, "firmware", "speed_kp_v_per_rad_s and speed_ki_v_per_rad"),
    SEEDED(SPEED_KI, "speed_ki", speed_ki_v_per_rad, "firmware", "speed_ki_v_per_rad and speed_kp_v_per_rad_s"),
    SEEDED(MAX_LINEAR_SPEED, "max_linear_speed", max_linear_speed_m_s, "firmware", "max_linear_speed_m_s"),
    SEEDED(MAX_ANGULAR_SPEED, "max_angular_speed", max_angular_speed_rad_s, "firmware", "max_angular_speed_rad_s"),
    SEEDED(MAX_LINEAR_ACCEL, "max_linear_accel", max_linear_accel_m_s2, "firmware", "max_linear_accel_m_s2"),
    SEEDED(MAX_ANGULAR_ACCEL, "max_angular_accel", max_angular_accel_rad_s2, "firmware",
           "max_angular_accel_rad_s2"),
};
#define N_SEEDED (sizeof seeded / sizeof seeded[0])

static double phys(const seeded_t *s, double raw)
{
    return raw * (double)s->scale_num / (double)s->scale_den;
}

#define DEFAULT_PHYS(NAME) \
    ((double)PARAM_##NAME##_DEFAULT_RAW * PARAM_##NAME##_SCALE_NUM / PARAM_##NAME##_SCALE_DEN)

robot_fw_limits_t factory_fw_limit_defaults(void)
{
    const robot_fw_limits_t defaults = {
        DEFAULT_PHYS(MAX_LINEAR_SPEED), DEFAULT_PHYS(MAX_ANGULAR_SPEED),
        DEFAULT_PHYS(MAX_LINEAR_ACCEL), DEFAULT_PHYS(MAX_ANGULAR_ACCEL),
    };
    return defaults;
}

/* Parameter s of robot r: its physical value in *v, its raw value in *raw;
 * true when the firmware's range holds it. */
static bool seeded_value(const robot_t *r, const seeded_t *s, double *v, double *raw)
{
    const robot_fw_limits_t defaults = factory_fw_limit_defaults();
    robot_fw_t fw;
    robot_fw_derive(r, &defaults, &fw);
    memcpy(v, (const char *)&fw + s->offset, sizeof *v);
    *raw = round(*v * (double)s->scale_den / (double)s->scale_num);
    const param_desc_t *d = params_desc(s->index);
    return *raw >= d->min_raw && *raw <= d->max_raw;
}

static bool seeded_in_range(const robot_t *r, void *ctx)
{
    double v, raw;
    return seeded_value(r, ctx, &v, &raw);
}

/* The one error line for parameter s out of range, naming the key to set and a
 * line: the key's own when the file gives it, else the line of the key that
 * makes the derived value what it is (robot_blame). */
static void out_of_range(const robot_t *r, const char *path, const seeded_t *s, double v, char *err,
                         size_t err_len)
{
    const param_desc_t *d = params_desc(s->index);
    char range[128];
    snprintf(range, sizeof range, "the firmware's range of %s, %.6g..%.6g", s->name, phys(s, d->min_raw),
             phys(s, d->max_raw));
    char key[64]; /* the key alone, without a partner */
    snprintf(key, sizeof key, "%.*s", (int)strcspn(s->key, " "), s->key);
    const uint32_t line = robot_key_line(r, s->section, key);
    if (line > 0) {
        snprintf(err, err_len, "%s:%u: [%s] %s: %.6g is outside %s", path, (unsigned)line, s->section, key, v,
                 range);
        return;
    }
    const char *bsec = NULL, *bkey = NULL;
    double bval = 0.0;
    const uint32_t bline = robot_blame(r, seeded_in_range, (void *)(uintptr_t)s, &bsec, &bkey, &bval);
    if (bline > 0)
        snprintf(err, err_len,
                 "%s:%u: [%s] %s = %.6g makes the derived %s %.6g, outside %s: set [%s] %s "
                 "(docs/robots.md §2), or change %s",
                 path, (unsigned)bline, bsec, bkey, bval, s->name, v, range, s->section, s->key, bkey);
    else if (strcmp(s->section, "firmware") == 0)
        snprintf(err, err_len, "%s: [%s] %s (not given) is derived as %.6g, outside %s: set [%s] %s (docs/robots.md §2)",
                 path, s->section, key, v, range, s->section, s->key);
    else
        snprintf(err, err_len, "%s: [%s] %s = %.6g is outside %s", path, s->section, key, v, range);
}

bool factory_params(const robot_t *r, const char *path, params_t *out, char *err, size_t err_len)
{
    params_defaults(out);
    for (size_t i = 0; i < N_SEEDED; i++) {
        const seeded_t *s = &seeded[i];
        double v, raw;
        if (!seeded_value(r, s, &v, &raw)) {
            if (err_len > 0)
                out_of_range(r, path, s, v, err, err_len);
            return false;
        }
        out->raw[s->index] = (int32_t)raw;
    }
    return true;
}

static bool store_erased(hal_t *hal)
{
    uint8_t b[32];
    const uint32_t size = hal_nvm_size(hal);
    for (uint32_t a = 0; a < size; a += sizeof b) {
        const uint32_t n = size - a < sizeof b ? size - a : (uint32_t)sizeof b;
        if (!hal_nvm_read(hal, a, b, n))
            return false;
        for (uint32_t k = 0; k < n; k++)
            if (b[k] != 0xFFu)
                return false;
    }
    return true;
}

bool factory_seed_store(hal_t *hal, const params_t *factory, const char *robot_path, const char *store_name,
                FILE *warn, char *err, size_t err_len)
{
    if (store_erased(hal)) {
        nvm_result_t rc = nvm_save(hal, factory);
        if (rc != NVM_OK && err_len > 0)
            snprintf(err, err_len, "%s: seeding the parameter store from %s failed (nvm_save %d)", store_name,
                     robot_path, (int)rc);
        return rc == NVM_OK;
    }
    params_t stored;
    if (nvm_load(hal, &stored) != NVM_OK)
        return true; /* torn or corrupt: the firmware's NVM_DEFAULTS says so */
    char line[1024];
    size_t len = 0;
    int differ = 0;
    for (size_t i = 0; i < N_SEEDED && len < sizeof line; i++) {
        const seeded_t *s = &seeded[i];
        if (stored.raw[s->index] == factory->raw[s->index])
            continue;
        int n = snprintf(line + len, sizeof line - len, "%s%s %.6g (file %.6g)", differ ? ", " : "", s->name,
                         phys(s, stored.raw[s->index]), phys(s, factory->raw[s->index]));
        len += n > 0 ? (size_t)n : 0u;
        differ++;
    }
    if (differ > 0 && warn != NULL)
        fprintf(warn, "ddrive-sim: warning: the parameter store %s keeps %d value%s that differ from %s: %s\n",
                store_name, differ, differ == 1 ? "" : "s", robot_path, line);
    return true;
}

void factory_print_json(FILE *f, const robot_t *r, const params_t *factory)
{
    robot_figures_t g;
    const double ilim = phys(&seeded[6], factory->raw[PARAM_CURRENT_LIMIT]);
    robot_figures(r, ilim, &g);
    fputs("{\"params\": {", f);
    for (size_t i = 0; i < N_SEEDED; i++)
        fprintf(f, "%s\"%s\": %.9g", i ? ", " : "", seeded[i].name, phys(&seeded[i], factory->raw[seeded[i].index]));
    fprintf(f,
            "}, \"figures\": {\"top_wheel_speed_rad_s\": %.9g, \"top_speed_m_s\": %.9g, "
            "\"stall_current_a\": %.9g, \"tau_v_s\": %.9g, \"volts_per_wheel_rad_s\": %.9g, "
            "\"max_linear_accel_m_s2\": %.9g, \"max_angular_accel_rad_s2\": %.9g, "
            "\"step_60_rise_bound_s\": %.9g}}\n",
            g.top_wheel_speed_rad_s, g.top_speed_m_s, g.stall_current_a, g.tau_v_s, g.volts_per_wheel_rad_s,
            g.max_linear_accel_m_s2, g.max_angular_accel_rad_s2,
            robot_min_rise_s(r, ilim, 0.6 * g.top_wheel_speed_rad_s));
}
