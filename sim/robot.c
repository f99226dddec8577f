/*
 * robot.c - default robot and robot-file (INI) loader, on Debian's inih.
 */
#include "robot.h"

#include <errno.h>
#include <ini.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void robot_defaults(robot_t *r)
{
    /* docs/simulator.md §4; origins of each number are in robots/default.ini. */
    r->mass_kg = 4.0;
    r->yaw_inertia_kg_m2 = 0.038667;
    r->com_offset_m = 0.03;
    r->wheel_separation_m = 0.20;
    r->wheel_radius_m = 0.05;
    r->wheel_inertia_kg_m2 = 1.25e-4;
    r->resistance_ohm = 2.1818;
    r->inductance_h = 0.001;
    r->torque_constant_nm_per_a = 0.011154;
    r->back_emf_v_s_per_rad = 0.011154;
    r->rotor_inertia_kg_m2 = 3.0e-6;
    r->viscous_friction_nm_s_per_rad = 2.1518e-6;
    r->gear_ratio = 30.0;
    r->gear_efficiency = 0.746;
    r->counts_per_motor_rev = 64;
    r->battery_voltage_v = 12.0;
}

typedef enum {
    RANGE_POSITIVE,   /* > 0 */
    RANGE_NONNEG,     /* >= 0 */
    RANGE_ANY,        /* any finite number */
    RANGE_EFFICIENCY, /* (0, 1] */
    RANGE_COUNT       /* integer >= 1 (stored as uint32_t) */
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
};
#define N_KEYS (sizeof keys / sizeof keys[0])

static const char *const sections[] = { "body", "wheel", "motor", "encoder", "battery" };

/* Returns NULL if v is acceptable for rng, else what is wrong. */
static const char *range_check(range_t rng, double v)
{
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
    return true;
}

/* Parser context. inih's handler gets no line number, so the reader below
 * (which inih calls once per line) counts lines itself. */
typedef struct {
    FILE *f;
    const char *path;
    robot_t work;
    bool seen[N_KEYS];
    int lineno;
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
        char *end = NULL;
        errno = 0;
        double v = strtod(value, &end);
        if (end == value || *end != '\0' || errno == ERANGE) {
            ctx_fail(c, section, name, "not a number", value);
            return 0;
        }
        const char *why = range_check(keys[i].range, v);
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
    parse_ctx_t c;
    memset(&c, 0, sizeof c);
    c.path = path;
    c.work = *r;
    c.err = err;
    c.err_len = err_len;
    c.f = fopen(path, "r");
    if (c.f == NULL) {
        if (err_len > 0)
            snprintf(err, err_len, "%s: cannot open: %s", path, strerror(errno));
        return false;
    }
    int rc = ini_parse_stream(ctx_read_line, &c, ctx_handler, &c);
    bool read_error = ferror(c.f) != 0;
    fclose(c.f);
    if (read_error) {
        if (err_len > 0)
            snprintf(err, err_len, "%s: read error", path);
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
    *r = c.work;
    return true;
}
