/*
 * robot.c - default robot and robot-file (INI) loader, on Debian's inih.
 */
#include "robot.h"

#include "ddrive_params.h"

/* The firmware's range of encoder_cpr (the DBC's, via the generated table). */
#define ROBOT_ENCODER_CPR_MAX ((double)PARAM_ENCODER_CPR_MAX_RAW * PARAM_ENCODER_CPR_SCALE_NUM / PARAM_ENCODER_CPR_SCALE_DEN)
#define ROBOT_ENCODER_CPR_MIN ((double)PARAM_ENCODER_CPR_MIN_RAW * PARAM_ENCODER_CPR_SCALE_NUM / PARAM_ENCODER_CPR_SCALE_DEN)
#define ROBOT_UNDERVOLTAGE_HYSTERESIS_V 0.5

#include <errno.h>
#include <ini.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* robots/default.ini, embedded at build time (Makefile: $(GEN)/default_robot.c):
 * the default robot's constants are written only there. */
extern const char robot_default_ini[];

static bool robot_load_stream(robot_t *r, FILE *f, const char *path, char *err, size_t err_len);

static const robot_fw_keys_t fw_keys_unset = { NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN, NAN };

void robot_defaults(robot_t *r)
{
    memset(r, 0, sizeof *r);
    /* [imperfections]: all off (docs/imperfections.md) */
    memset(&r->imp, 0, sizeof r->imp);
    for (int k = 0; k < 2; k++) {
        r->imp.resistance_scale[k] = 1.0;
        r->imp.motor_constant_scale[k] = 1.0;
    }
    r->imp.gear_stiffness_nm_per_rad = 100.0; /* §3: only used with backlash_rad > 0 */
    r->imp.slip_speed_m_s = 0.01;             /* §4: only used with mu > 0 */
    r->imp.pwm_frequency_hz = 20000.0;        /* §7: only used with dead_time_s > 0 */
    char err[256];
    FILE *f = fmemopen((void *)(uintptr_t)robot_default_ini, strlen(robot_default_ini), "r");
    if (f == NULL || !robot_load_stream(r, f, "robots/default.ini (built in)", err, sizeof err)) {
        /* only a broken build gets here: test_robot loads the same text */
        fprintf(stderr, "ddrive-sim: %s\n", f == NULL ? "fmemopen failed" : err);
        abort();
    }
    memset(r->key_line, 0, sizeof r->key_line); /* the defaults come from no file */
}

bool robot_imp_dynamic(const robot_t *r)
{
    const robot_imp_t *m = &r->imp;
    for (int k = 0; k < 2; k++)
        if (m->wheel_radius_m[k] != 0.0 || m->resistance_scale[k] != 1.0 || m->motor_constant_scale[k] != 1.0)
            return true;
    return m->effective_track_m != 0.0 || m->coulomb_friction_nm != 0.0 || m->static_friction_nm != 0.0 ||
           m->backlash_rad != 0.0 || m->mu != 0.0;
}

typedef enum {
    RANGE_POSITIVE,   /* > 0 */
    RANGE_NONNEG,     /* >= 0 */
    RANGE_ANY,        /* any finite number */
    RANGE_EFFICIENCY, /* (0, 1] */
    RANGE_COUNT,      /* integer >= 1 (stored as uint32_t) */
    RANGE_OPT_POSITIVE, /* > 0 in a file; 0 in memory means "not set" */
    RANGE_PROBABILITY,  /* [0, 1) */
    RANGE_FW_POSITIVE,  /* [firmware]: NaN (not given: derived) or > 0 */
    RANGE_FW_NONNEG,    /* [firmware]: NaN (not given: derived) or >= 0 */
    RANGE_SEED          /* decimal integer 0..2^64-1 (stored as uint64_t) */
} range_t;

typedef struct {
    const char *section;
    const char *key;
    size_t offset;
    range_t range;
} key_desc_t;

#define KEY(sec, name, field, rng) { sec, name, offsetof(robot_t, field), rng }
static const key_desc_t keys[] = {
    KEY("body", "mass_kg", mass_kg, RANGE_POSITIVE),
    KEY("body", "yaw_inertia_kg_m2", yaw_inertia_kg_m2, RANGE_POSITIVE),
    KEY("body", "com_offset_m", com_offset_m, RANGE_ANY),
    KEY("body", "wheel_separation_m", wheel_separation_m, RANGE_POSITIVE),
    KEY("wheel", "radius_m", wheel_radius_m, RANGE_POSITIVE),
    KEY("wheel", "inertia_kg_m2", wheel_inertia_kg_m2, RANGE_NONNEG),
    KEY("motor", "resistance_ohm", resistance_ohm, RANGE_POSITIVE),
    KEY("motor", "inductance_h", inductance_h, RANGE_NONNEG),
    KEY("motor", "torque_constant_nm_per_a", torque_constant_nm_per_a, RANGE_POSITIVE),
    KEY("motor", "back_emf_v_s_per_rad", back_emf_v_s_per_rad, RANGE_POSITIVE),
    KEY("motor", "rotor_inertia_kg_m2", rotor_inertia_kg_m2, RANGE_NONNEG),
    KEY("motor", "viscous_friction_nm_s_per_rad", viscous_friction_nm_s_per_rad, RANGE_NONNEG),
    KEY("motor", "gear_ratio", gear_ratio, RANGE_POSITIVE),
    KEY("motor", "gear_efficiency", gear_efficiency, RANGE_EFFICIENCY),
    KEY("encoder", "counts_per_motor_rev", counts_per_motor_rev, RANGE_COUNT),
    KEY("battery", "voltage_v", battery_voltage_v, RANGE_POSITIVE),
    KEY("firmware", "current_limit_a", fw.current_limit_a, RANGE_FW_POSITIVE),
    KEY("firmware", "undervoltage_trip_v", fw.undervoltage_trip_v, RANGE_FW_POSITIVE),
    KEY("firmware", "control_bandwidth_hz", fw.control_bandwidth_hz, RANGE_FW_POSITIVE),
    KEY("firmware", "speed_kp_v_per_rad_s", fw.speed_kp_v_per_rad_s, RANGE_FW_NONNEG),
    KEY("firmware", "speed_ki_v_per_rad", fw.speed_ki_v_per_rad, RANGE_FW_NONNEG),
    KEY("firmware", "max_linear_speed_m_s", fw.max_linear_speed_m_s, RANGE_FW_POSITIVE),
    KEY("firmware", "max_angular_speed_rad_s", fw.max_angular_speed_rad_s, RANGE_FW_POSITIVE),
    KEY("firmware", "max_linear_accel_m_s2", fw.max_linear_accel_m_s2, RANGE_FW_POSITIVE),
    KEY("firmware", "max_angular_accel_rad_s2", fw.max_angular_accel_rad_s2, RANGE_FW_POSITIVE),
    /* [imperfections]: docs/imperfections.md, every item off by default */
    KEY("imperfections", "seed", imp.seed, RANGE_SEED),
    KEY("imperfections", "wheel_radius_left_m", imp.wheel_radius_m[0], RANGE_OPT_POSITIVE),
    KEY("imperfections", "wheel_radius_right_m", imp.wheel_radius_m[1], RANGE_OPT_POSITIVE),
    KEY("imperfections", "effective_track_m", imp.effective_track_m, RANGE_OPT_POSITIVE),
    KEY("imperfections", "resistance_scale_left", imp.resistance_scale[0], RANGE_POSITIVE),
    KEY("imperfections", "resistance_scale_right", imp.resistance_scale[1], RANGE_POSITIVE),
    KEY("imperfections", "motor_constant_scale_left", imp.motor_constant_scale[0], RANGE_POSITIVE),
    KEY("imperfections", "motor_constant_scale_right", imp.motor_constant_scale[1], RANGE_POSITIVE),
    KEY("imperfections", "coulomb_friction_nm", imp.coulomb_friction_nm, RANGE_NONNEG),
    KEY("imperfections", "static_friction_nm", imp.static_friction_nm, RANGE_NONNEG),
    KEY("imperfections", "backlash_rad", imp.backlash_rad, RANGE_NONNEG),
    KEY("imperfections", "gear_stiffness_nm_per_rad", imp.gear_stiffness_nm_per_rad, RANGE_POSITIVE),
    KEY("imperfections", "mu", imp.mu, RANGE_OPT_POSITIVE),
    KEY("imperfections", "caster_offset_m", imp.caster_offset_m, RANGE_ANY),
    KEY("imperfections", "slip_speed_m_s", imp.slip_speed_m_s, RANGE_POSITIVE),
    KEY("imperfections", "encoder_noise_counts", imp.encoder_noise_counts, RANGE_NONNEG),
    KEY("imperfections", "encoder_miss_probability", imp.encoder_miss_probability, RANGE_PROBABILITY),
    KEY("imperfections", "current_offset_left_a", imp.current_offset_a[0], RANGE_ANY),
    KEY("imperfections", "current_offset_right_a", imp.current_offset_a[1], RANGE_ANY),
    KEY("imperfections", "current_noise_a", imp.current_noise_a, RANGE_NONNEG),
    KEY("imperfections", "dead_time_s", imp.dead_time_s, RANGE_NONNEG),
    KEY("imperfections", "pwm_frequency_hz", imp.pwm_frequency_hz, RANGE_POSITIVE),
};
#define N_KEYS (sizeof keys / sizeof keys[0])
_Static_assert(N_KEYS <= ROBOT_KEYS_MAX, "robot_t.key_line is too short for the key table");

static const char *const sections[] = { "body", "wheel", "motor", "encoder", "battery", "firmware", "imperfections" };

/* Returns NULL if v is acceptable for rng, else what is wrong. */
static const char *range_check(range_t rng, double v)
{
    if ((rng == RANGE_FW_POSITIVE || rng == RANGE_FW_NONNEG) && isnan(v))
        return NULL;
    if (!isfinite(v))
        return "not a finite number";
    switch (rng) {
    case RANGE_POSITIVE:
        return v > 0.0 ? NULL : "must be > 0";
    case RANGE_NONNEG:
        return v >= 0.0 ? NULL : "must be >= 0";
    case RANGE_ANY:
        return NULL;
    case RANGE_EFFICIENCY:
        return (v > 0.0 && v <= 1.0) ? NULL : "must be in (0, 1]";
    case RANGE_COUNT:
        if (v != floor(v))
            return "must be an integer";
        return (v >= 1.0 && v <= 4294967295.0) ? NULL : "must be an integer >= 1";
    case RANGE_OPT_POSITIVE:
        return v >= 0.0 ? NULL : "must be > 0";
    case RANGE_PROBABILITY:
        return (v >= 0.0 && v < 1.0) ? NULL : "must be in [0, 1)";
    case RANGE_SEED:
        return NULL;
    case RANGE_FW_POSITIVE:
        return v > 0.0 ? NULL : "must be > 0";
    case RANGE_FW_NONNEG:
        return v >= 0.0 ? NULL : "must be >= 0";
    }
    return "bad range";
}

static double field_get(const robot_t *r, const key_desc_t *k)
{
    const char *base = (const char *)r + k->offset;
    if (k->range == RANGE_COUNT) {
        uint32_t u;
        memcpy(&u, base, sizeof u);
        return (double)u;
    }
    if (k->range == RANGE_SEED)
        return 0.0; /* every seed is valid */
    double d;
    memcpy(&d, base, sizeof d);
    return d;
}

static void field_set(robot_t *r, const key_desc_t *k, double v)
{
    char *base = (char *)r + k->offset;
    if (k->range == RANGE_COUNT) {
        uint32_t u = (uint32_t)v;
        memcpy(base, &u, sizeof u);
    } else {
        memcpy(base, &v, sizeof v);
    }
}

/* Put key k of r back to its value in from. */
static void field_copy(robot_t *r, const robot_t *from, const key_desc_t *k)
{
    const size_t size = k->range == RANGE_COUNT ? sizeof(uint32_t) : k->range == RANGE_SEED ? sizeof(uint64_t)
                                                                                           : sizeof(double);
    memcpy((char *)r + k->offset, (const char *)from + k->offset, size);
}

static size_t key_index_in(const char *section, const char *name)
{
    for (size_t i = 0; i < N_KEYS; i++)
        if (strcmp(keys[i].section, section) == 0 && strcmp(keys[i].key, name) == 0)
            return i;
    return 0; /* not reached: names below are in the table */
}

static size_t key_index(const char *name)
{
    return key_index_in("imperfections", name);
}

/* Checks across [imperfections] keys (docs/imperfections.md). Returns NULL if
 * fine, else what is wrong, with *key the index of the key to blame. */
static const char *imp_cross_check(const robot_t *r, size_t *key)
{
    const robot_imp_t *m = &r->imp;
    if (m->static_friction_nm != 0.0 && m->static_friction_nm < m->coulomb_friction_nm) {
        *key = key_index("static_friction_nm");
        return "must be >= coulomb_friction_nm";
    }
    if (m->mu > 0.0) {
        if (m->caster_offset_m == 0.0 && r->com_offset_m != 0.0) {
            *key = key_index("mu");
            return "needs caster_offset_m (the normal load comes from the CoM and caster positions)";
        }
        if (m->caster_offset_m != 0.0) {
            const double q = r->com_offset_m / m->caster_offset_m;
            if (!(q >= 0.0 && q < 1.0)) {
                *key = key_index("caster_offset_m");
                return "the CoM must lie between the axle and the caster (0 <= d / caster_offset_m < 1)";
            }
        }
    }
    if (m->dead_time_s * m->pwm_frequency_hz >= 1.0) {
        *key = key_index("dead_time_s");
        return "must be shorter than the PWM period";
    }
    return NULL;
}

/* The checks across keys (docs/robots.md §3): what the firmware cannot be
 * configured with. Returns NULL if r is consistent, else what is wrong in
 * why (a buffer of why_len) with *blame the index of the key to name. */
static const char *fw_cross_check(const robot_t *r, size_t *blame, char *why, size_t why_len)
{
    const double stall_a = r->battery_voltage_v / r->resistance_ohm;
    const double cpr = (double)r->counts_per_motor_rev * r->gear_ratio;
    if (cpr > ROBOT_ENCODER_CPR_MAX || cpr < ROBOT_ENCODER_CPR_MIN) {
        *blame = key_index_in("encoder", "counts_per_motor_rev");
        snprintf(why, why_len,
                 "x [motor] gear_ratio = %.6g counts per wheel revolution, outside the firmware's "
                 "encoder_cpr range %.0f..%.0f",
                 cpr, (double)ROBOT_ENCODER_CPR_MIN, (double)ROBOT_ENCODER_CPR_MAX);
        return why;
    }
    if (r->fw.current_limit_a > stall_a) {
        *blame = key_index_in("firmware", "current_limit_a");
        snprintf(why, why_len,
                 "%.6g A is above the stall current ([battery] voltage_v / [motor] resistance_ohm = "
                 "%.6g A)",
                 r->fw.current_limit_a, stall_a);
        return why;
    }
    if (r->fw.undervoltage_trip_v >= r->battery_voltage_v - ROBOT_UNDERVOLTAGE_HYSTERESIS_V) {
        *blame = key_index_in("firmware", "undervoltage_trip_v");
        snprintf(why, why_len,
                 "%.6g V is not below [battery] voltage_v (%.6g V) by the %.1f V the fault needs to "
                 "clear",
                 r->fw.undervoltage_trip_v, r->battery_voltage_v, ROBOT_UNDERVOLTAGE_HYSTERESIS_V);
        return why;
    }
    if (isnan(r->fw.speed_kp_v_per_rad_s) != isnan(r->fw.speed_ki_v_per_rad)) {
        *blame = isnan(r->fw.speed_kp_v_per_rad_s) ? key_index_in("firmware", "speed_ki_v_per_rad")
                                                   : key_index_in("firmware", "speed_kp_v_per_rad_s");
        snprintf(why, why_len, "give speed_kp_v_per_rad_s and speed_ki_v_per_rad together, or neither");
        return why;
    }
    return NULL;
}

/* The body's check across keys (docs/robots.md §3): a centre of mass farther
 * from the axle than the track is wide is not a differential-drive base, and
 * its inertia about the axle (m d^2) would swamp every other term. */
static const char *body_cross_check(const robot_t *r, size_t *key)
{
    if (fabs(r->com_offset_m) > r->wheel_separation_m) {
        *key = key_index_in("body", "com_offset_m");
        return "must be within +-wheel_separation_m of the axle";
    }
    return NULL;
}

/* Every check across keys: the body's, the imperfections' and the firmware's. */
static const char *cross_check(const robot_t *r, size_t *key, char *why, size_t why_len)
{
    const char *w = body_cross_check(r, key);
    if (w == NULL)
        w = imp_cross_check(r, key);
    return w != NULL ? w : fw_cross_check(r, key, why, why_len);
}

bool robot_validate(const robot_t *r, char *err, size_t err_len)
{
    for (size_t i = 0; i < N_KEYS; i++) {
        const char *why = range_check(keys[i].range, field_get(r, &keys[i]));
        if (why != NULL) {
            if (err_len > 0)
                snprintf(err, err_len, "[%s] %s: %s", keys[i].section, keys[i].key, why);
            return false;
        }
    }
    size_t k = 0;
    char buf[200];
    const char *why = cross_check(r, &k, buf, sizeof buf);
    if (why != NULL) {
        if (err_len > 0)
            snprintf(err, err_len, "[%s] %s: %s", keys[k].section, keys[k].key, why);
        return false;
    }
    return true;
}

uint32_t robot_key_line(const robot_t *r, const char *section, const char *key)
{
    for (size_t i = 0; i < N_KEYS; i++)
        if (strcmp(keys[i].section, section) == 0 && strcmp(keys[i].key, key) == 0)
            return r->key_line[i];
    return 0;
}

uint32_t robot_blame(const robot_t *r, bool (*ok)(const robot_t *r, void *ctx), void *ctx,
                     const char **section, const char **key, double *value)
{
    static robot_t base, trial; /* large: off the stack; the simulator is single-threaded */
    robot_defaults(&base);
    base.fw = fw_keys_unset; /* a [firmware] key not given is derived */
    uint32_t best = 0;
    size_t blame = 0;
    for (size_t i = 0; i < N_KEYS; i++) {
        if (r->key_line[i] == 0 || (best != 0 && r->key_line[i] >= best))
            continue; /* not given, or later in the file than one found */
        trial = *r;
        field_copy(&trial, &base, &keys[i]);
        if (ok(&trial, ctx)) {
            best = r->key_line[i];
            blame = i;
        }
    }
    if (best != 0) {
        *section = keys[blame].section;
        *key = keys[blame].key;
        *value = field_get(r, &keys[blame]);
    }
    return best;
}

/* Parser context. inih's handler gets no line number, so the reader below
 * (which inih calls once per line) counts lines itself. */
typedef struct {
    FILE *f;
    const char *path;
    robot_t work;
    bool seen[N_KEYS];
    int lineno;
    bool binary;              /* a NUL or another control byte: not a text file */
    bool failed;
    char *err;
    size_t err_len;
} parse_ctx_t;

static void ctx_fail(parse_ctx_t *c, const char *section, const char *key, const char *why,
                     const char *value)
{
    if (c->failed)
        return; /* keep the first error */
    c->failed = true;
    if (c->err_len == 0)
        return;
    if (section != NULL && key != NULL && value != NULL)
        snprintf(c->err, c->err_len, "%s:%d: [%s] %s: %s: '%s'", c->path, c->lineno, section, key,
                 why, value);
    else if (section != NULL && key != NULL)
        snprintf(c->err, c->err_len, "%s:%d: [%s] %s: %s", c->path, c->lineno, section, key, why);
    else if (section != NULL)
        snprintf(c->err, c->err_len, "%s:%d: [%s]: %s", c->path, c->lineno, section, why);
    else
        snprintf(c->err, c->err_len, "%s:%d: %s", c->path, c->lineno, why);
}

static bool section_known(const char *s)
{
    for (size_t i = 0; i < sizeof sections / sizeof sections[0]; i++)
        if (strcmp(s, sections[i]) == 0)
            return true;
    return false;
}

/* fgets-like reader for ini_parse_stream: reads one whole line, strips its
 * leading white space (so an indented line is never taken as inih's multi-line
 * continuation of the previous value), counts it, and checks section headers
 * (inih reports nothing for a section without keys). */
static char *ctx_read_line(char *str, int num, void *stream)
{
    parse_ctx_t *c = stream;
    int ch;
    size_t n = 0;
    size_t cap = (size_t)num - 1; /* room for the NUL */
    bool any = false, leading = true, too_long = false;

    while ((ch = fgetc(c->f)) != EOF) {
        any = true;
        if ((ch < 0x20 && ch != '\t' && ch != '\n' && ch != '\r') || ch == 0x7F)
            c->binary = true; /* a NUL would end the line early for inih: caught below */
        if (leading && (ch == ' ' || ch == '\t'))
            continue;
        leading = false;
        if (n + 1 < cap) /* keep one byte for the '\n' inih expects */
            str[n++] = (char)ch;
        else if (ch != '\n' && ch != '\r')
            too_long = true;
        if (ch == '\n')
            break;
    }
    if (!any)
        return NULL;
    str[n] = '\0';
    c->lineno++;
    if (c->binary) {
        ctx_fail(c, NULL, NULL, "not a text file (a control byte such as NUL): not a robot file", NULL);
        str[0] = '\0';
        return str;
    }
    if (too_long) {
        ctx_fail(c, NULL, NULL, "line too long", NULL);
        str[0] = '\0';
        return str;
    }
    /* inih's own syntax errors are only returned as a line number at the end,
     * after later lines have been handled: catch them here, in line order. */
    if (str[0] == '[' && strchr(str, ']') == NULL) {
        ctx_fail(c, NULL, NULL, "syntax error (expected [section] or key = value)", NULL);
    } else if (str[0] != '[' && str[0] != ';' && str[0] != '#' && str[0] != '\n' && str[0] != '\r' &&
               str[0] != '\0' && strpbrk(str, "=:") == NULL) {
        ctx_fail(c, NULL, NULL, "syntax error (expected [section] or key = value)", NULL);
    }
    if (str[0] == '[') {
        char name[64];
        const char *end = strchr(str, ']');
        size_t len = end ? (size_t)(end - str - 1) : 0;
        if (end != NULL && len < sizeof name) {
            memcpy(name, str + 1, len);
            name[len] = '\0';
            /* raw name, exactly as inih will pass it to the handler */
            if (!section_known(name))
                ctx_fail(c, name, NULL, "unknown section", NULL);
        }
    }
    return str;
}

static int ctx_handler(void *user, const char *section, const char *name, const char *value)
{
    parse_ctx_t *c = user;
    if (section[0] == '\0') {
        ctx_fail(c, NULL, NULL, "key outside any section", NULL);
        return 0;
    }
    if (!section_known(section)) {
        ctx_fail(c, section, NULL, "unknown section", NULL);
        return 0;
    }
    for (size_t i = 0; i < N_KEYS; i++) {
        if (strcmp(keys[i].section, section) != 0 || strcmp(keys[i].key, name) != 0)
            continue;
        if (c->seen[i]) {
            ctx_fail(c, section, name, "duplicate key", NULL);
            return 0;
        }
        c->seen[i] = true;
        c->work.key_line[i] = (uint32_t)c->lineno;
        char *end = NULL;
        errno = 0;
        if (keys[i].range == RANGE_SEED) {
            /* strtoull accepts a sign and blanks: insist on plain digits */
            unsigned long long u = value[0] >= '0' && value[0] <= '9' ? strtoull(value, &end, 10) : 0;
            if (end == NULL || end == value || *end != '\0' || errno == ERANGE) {
                ctx_fail(c, section, name, "not an integer seed", value);
                return 0;
            }
            const uint64_t seed = (uint64_t)u;
            memcpy((char *)&c->work + keys[i].offset, &seed, sizeof seed);
            return 1;
        }
        double v = strtod(value, &end);
        if (end == value || *end != '\0' || errno == ERANGE) {
            ctx_fail(c, section, name, "not a number", value);
            return 0;
        }
        const char *why = keys[i].range == RANGE_OPT_POSITIVE && v == 0.0 ? "must be > 0"
                                                                           : range_check(keys[i].range, v);
        if (why != NULL) {
            ctx_fail(c, section, name, why, NULL);
            return 0;
        }
        field_set(&c->work, &keys[i], v);
        return 1;
    }
    ctx_fail(c, section, name, "unknown key", NULL);
    return 0;
}

bool robot_load(robot_t *r, const char *path, char *err, size_t err_len)
{
    if (err_len > 0)
        err[0] = '\0';
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        if (err_len > 0)
            snprintf(err, err_len, "%s: cannot open: %s", path, strerror(errno));
        return false;
    }
    return robot_load_stream(r, f, path, err, err_len);
}

/* Parse f (closed here) over *r. */
static bool robot_load_stream(robot_t *r, FILE *f, const char *path, char *err, size_t err_len)
{
    if (err_len > 0)
        err[0] = '\0';
    parse_ctx_t c;
    memset(&c, 0, sizeof c);
    c.path = path;
    c.work = *r;
    /* [firmware] keys are not inherited from the default robot: a missing one is
     * derived from this robot's physics (docs/robots.md §2) */
    c.work.fw = fw_keys_unset;
    memset(c.work.key_line, 0, sizeof c.work.key_line); /* the lines of this file only */
    c.err = err;
    c.err_len = err_len;
    c.f = f;
    int rc = ini_parse_stream(ctx_read_line, &c, ctx_handler, &c);
    const int read_errno = ferror(c.f) ? errno : 0;
    fclose(c.f);
    if (read_errno != 0) {
        if (err_len > 0)
            snprintf(err, err_len, "%s: cannot read: %s", path, strerror(read_errno));
        return false;
    }
    if (c.failed)
        return false;
    if (rc != 0) {
        /* inih's own syntax error (no '=' on a line, unclosed '['). */
        c.lineno = rc > 0 ? rc : c.lineno;
        ctx_fail(&c, NULL, NULL, "syntax error (expected [section] or key = value)", NULL);
        return false;
    }
    size_t k = 0;
    char buf[200];
    const char *why = cross_check(&c.work, &k, buf, sizeof buf);
    if (why != NULL) {
        c.lineno = (int)c.work.key_line[k];
        if (c.lineno > 0)
            ctx_fail(&c, keys[k].section, keys[k].key, why, NULL);
        else if (err_len > 0)
            snprintf(err, err_len, "%s: [%s] %s (not given: the default): %s", path, keys[k].section,
                     keys[k].key, why);
        return false;
    }
    *r = c.work;
    return true;
}

/* ------------------------------------------------------------------ firmware configuration */

void robot_figures(const robot_t *r, double current_limit_a, robot_figures_t *f)
{
    /* docs/model.md §4 and §6 */
    const double n = r->gear_ratio, eta = r->gear_efficiency;
    const double k_tau = eta * n * r->torque_constant_nm_per_a;
    const double k_e = n * r->back_emf_v_s_per_rad;
    const double b_v = eta * n * n * r->viscous_friction_nm_s_per_rad;
    const double a = k_tau / r->resistance_ohm;
    const double c = k_tau * k_e / r->resistance_ohm + b_v;
    const double j_w = r->wheel_inertia_kg_m2 + eta * n * n * r->rotor_inertia_kg_m2;
    const double rad = r->wheel_radius_m, b = r->wheel_separation_m / 2.0;
    const double m_eff = r->mass_kg + 2.0 * j_w / (rad * rad);
    const double i_eff = r->yaw_inertia_kg_m2 + r->mass_kg * r->com_offset_m * r->com_offset_m +
                         2.0 * b * b * j_w / (rad * rad);
    f->volts_per_wheel_rad_s = c / a;
    f->top_wheel_speed_rad_s = r->battery_voltage_v * a / c;
    f->top_speed_m_s = rad * f->top_wheel_speed_rad_s;
    f->stall_current_a = r->battery_voltage_v / r->resistance_ohm;
    f->wheel_inertia_straight_kg_m2 = m_eff * rad * rad / 2.0;
    f->tau_v_s = f->wheel_inertia_straight_kg_m2 / c;
    f->max_linear_accel_m_s2 = 2.0 * k_tau * current_limit_a / (rad * m_eff);
    f->max_angular_accel_rad_s2 = 2.0 * b * k_tau * current_limit_a / (rad * i_eff);
}

/* The derived values round to the parameters' resolution later; these rules are
 * docs/robots.md §2's. */
#define CURRENT_LIMIT_OF_STALL 0.7     /* current limit: 70 % of the stall current */
#define UNDERVOLTAGE_OF_BATTERY 0.75   /* undervoltage trip: 75 % of the nominal battery */
#define CONTROL_BANDWIDTH_HZ 7.0       /* closed-loop speed bandwidth placed by the gains */
#define SPEED_OF_TOP 0.9               /* speed limits at most 90 % of the no-load top speed */
#define ACCEL_OF_MAX 0.5               /* accel limits at most half of what the current limit gives */

void robot_fw_derive(const robot_t *r, const robot_fw_limits_t *defaults, robot_fw_t *out)
{
    const robot_fw_keys_t *k = &r->fw;
    robot_figures_t fig;
    robot_figures(r, 1.0, &fig);
    out->wheel_radius_m = r->wheel_radius_m;
    out->wheel_separation_m = r->wheel_separation_m;
    out->encoder_cpr = round((double)r->counts_per_motor_rev * r->gear_ratio);
    out->gear_ratio = r->gear_ratio;
    out->motor_resistance_ohm = r->resistance_ohm;
    out->motor_back_emf_v_s_per_rad = r->back_emf_v_s_per_rad;
    out->current_limit_a = isnan(k->current_limit_a) ? CURRENT_LIMIT_OF_STALL * fig.stall_current_a
                                                     : k->current_limit_a;
    robot_figures(r, out->current_limit_a, &fig);
    out->undervoltage_trip_v = isnan(k->undervoltage_trip_v)
                                   ? UNDERVOLTAGE_OF_BATTERY * r->battery_voltage_v
                                   : k->undervoltage_trip_v;
    out->control_bandwidth_hz = isnan(k->control_bandwidth_hz) ? CONTROL_BANDWIDTH_HZ
                                                               : k->control_bandwidth_hz;
    if (isnan(k->speed_kp_v_per_rad_s)) {
        /* PI zero on the straight-line pole, crossover at the bandwidth:
         * ki = w_c c/a, kp = ki tau_v (docs/robots.md §2) */
        const double w_c = 2.0 * M_PI * out->control_bandwidth_hz;
        out->speed_ki_v_per_rad = w_c * fig.volts_per_wheel_rad_s;
        out->speed_kp_v_per_rad_s = out->speed_ki_v_per_rad * fig.tau_v_s;
    } else {
        out->speed_kp_v_per_rad_s = k->speed_kp_v_per_rad_s;
        out->speed_ki_v_per_rad = k->speed_ki_v_per_rad;
    }
    const double b = r->wheel_separation_m / 2.0;
    out->max_linear_speed_m_s = isnan(k->max_linear_speed_m_s)
                                    ? fmin(defaults->max_linear_speed_m_s, SPEED_OF_TOP * fig.top_speed_m_s)
                                    : k->max_linear_speed_m_s;
    out->max_angular_speed_rad_s =
        isnan(k->max_angular_speed_rad_s)
            ? fmin(defaults->max_angular_speed_rad_s, SPEED_OF_TOP * fig.top_speed_m_s / b)
            : k->max_angular_speed_rad_s;
    out->max_linear_accel_m_s2 =
        isnan(k->max_linear_accel_m_s2)
            ? fmin(defaults->max_linear_accel_m_s2, ACCEL_OF_MAX * fig.max_linear_accel_m_s2)
            : k->max_linear_accel_m_s2;
    out->max_angular_accel_rad_s2 =
        isnan(k->max_angular_accel_rad_s2)
            ? fmin(defaults->max_angular_accel_rad_s2, ACCEL_OF_MAX * fig.max_angular_accel_rad_s2)
            : k->max_angular_accel_rad_s2;
}

double robot_min_rise_s(const robot_t *r, double current_limit_a, double target_rad_s)
{
    /* J w' = K_tau i - B_v w, i = min(I_lim, (E - K_e w)/R): the fastest a
     * current-limited drive can go; integrated finely (the bound, not a model
     * of the controller). */
    robot_figures_t fig;
    robot_figures(r, current_limit_a, &fig);
    const double n = r->gear_ratio, eta = r->gear_efficiency;
    const double k_tau = eta * n * r->torque_constant_nm_per_a;
    const double k_e = n * r->back_emf_v_s_per_rad;
    const double b_v = eta * n * n * r->viscous_friction_nm_s_per_rad;
    const double j = fig.wheel_inertia_straight_kg_m2;
    if (target_rad_s >= fig.top_wheel_speed_rad_s)
        return INFINITY;
    const double dt = 1e-6;
    double w = 0.0, t = 0.0, t10 = -1.0;
    while (w < 0.9 * target_rad_s) {
        double i = fmin(current_limit_a, (r->battery_voltage_v - k_e * w) / r->resistance_ohm);
        w += dt * (k_tau * i - b_v * w) / j;
        t += dt;
        if (t10 < 0.0 && w >= 0.1 * target_rad_s)
            t10 = t;
        if (t > 1e3)
            return INFINITY;
    }
    return t - t10;
}
