/*
 * openloop.c - the plant alone on a voltage schedule (docs/simulator.md §5).
 */
#include "openloop.h"

#include <errno.h>
#include <stdint.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plant.h"

#define OPENLOOP_STEP_MAX_NS 1000000 /* plant advanced by at most one control period */
#define OPENLOOP_T_MAX_S 9.0e6      /* input times up to ~100 days (int64 ns with margin) */

typedef struct {
    int64_t t_ns;             /* row time, rounded to the nanosecond */
    double left_v, right_v;
} row_t;

static const char in_header[] = "t,left_voltage,right_voltage";
static const char out_header[] =
    "t,x,y,theta,v,omega,left_speed,right_speed,left_current,right_current\n";

/* Strip a trailing "\n" / "\r\n". */
static void chomp(char *s)
{
    size_t n = strlen(s);
    while (n > 0 && (s[n - 1] == '\n' || s[n - 1] == '\r'))
        s[--n] = '\0';
}

static bool blank(const char *s)
{
    for (; *s; s++)
        if (*s != ' ' && *s != '\t')
            return false;
    return true;
}

/* One field: a finite number with optional surrounding blanks. */
static bool parse_field(const char *s, double *out)
{
    char *end = NULL;
    errno = 0;
    double v = strtod(s, &end);
    if (end == s || errno == ERANGE || !isfinite(v))
        return false;
    while (*end == ' ' || *end == '\t')
        end++;
    if (*end != '\0')
        return false;
    *out = v;
    return true;
}

static int read_rows(const char *path, row_t **rows_out, size_t *n_out, char *err, size_t err_len)
{
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        snprintf(err, err_len, "--open-loop %s: cannot open: %s", path, strerror(errno));
        return 2; /* a bad argument, as a missing --replay or --robot file */
    }
    row_t *rows = NULL;
    size_t n = 0, cap = 0;
    char line[512];
    long lineno = 0;
    int rc = 0;
    bool header = false;
    while (fgets(line, sizeof line, f) != NULL) {
        lineno++;
        if (strchr(line, '\n') == NULL && !feof(f)) {
            snprintf(err, err_len, "%s:%ld: line too long", path, lineno);
            rc = 2;
            goto out;
        }
        chomp(line);
        if (!header) {
            if (strcmp(line, in_header) != 0) {
                snprintf(err, err_len, "%s:%ld: bad header, expected '%s'", path, lineno, in_header);
                rc = 2;
                goto out;
            }
            header = true;
            continue;
        }
        if (blank(line))
            continue;
        /* exactly three comma-separated fields */
        char *fields[4];
        int nf = 0;
        char *p = line;
        fields[nf++] = p;
        for (; *p; p++) {
            if (*p == ',') {
                *p = '\0';
                if (nf == 4)
                    break;
                fields[nf++] = p + 1;
            }
        }
        if (nf != 3) {
            snprintf(err, err_len, "%s:%ld: expected 3 columns (t,left_voltage,right_voltage), got %s",
                     path, lineno, nf > 3 ? "more" : (nf == 2 ? "2" : "1"));
            rc = 2;
            goto out;
        }
        row_t r;
        double t_s;
        static const char *const names[3] = { "t", "left_voltage", "right_voltage" };
        double *dst[3] = { &t_s, &r.left_v, &r.right_v };
        for (int k = 0; k < 3; k++) {
            if (!parse_field(fields[k], dst[k])) {
                snprintf(err, err_len, "%s:%ld: %s: not a number: '%s'", path, lineno, names[k], fields[k]);
                rc = 2;
                goto out;
            }
        }
        if (t_s < 0.0) {
            snprintf(err, err_len, "%s:%ld: t: must be >= 0, got %g", path, lineno, t_s);
            rc = 2;
            goto out;
        }
        if (n == 0 && t_s != 0.0) {
            snprintf(err, err_len, "%s:%ld: t: the first row must be at t = 0, got %g", path, lineno, t_s);
            rc = 2;
            goto out;
        }
        if (t_s > OPENLOOP_T_MAX_S) {
            snprintf(err, err_len, "%s:%ld: t: too large (> %g s), got %g", path, lineno, OPENLOOP_T_MAX_S, t_s);
            rc = 2;
            goto out;
        }
        r.t_ns = llround(t_s * 1e9);
        if (n > 0 && !(r.t_ns > rows[n - 1].t_ns)) {
            snprintf(err, err_len, "%s:%ld: t: must increase (by >= 1 ns), got %.9g after %.9g", path,
                     lineno, t_s, (double)rows[n - 1].t_ns * 1e-9);
            rc = 2;
            goto out;
        }
        if (n == cap) {
            size_t ncap = cap ? 2 * cap : 64;
            row_t *nr = realloc(rows, ncap * sizeof *nr);
            if (nr == NULL) {
                snprintf(err, err_len, "%s: out of memory", path);
                rc = 1;
                goto out;
            }
            rows = nr;
            cap = ncap;
        }
        rows[n++] = r;
    }
    if (ferror(f)) {
        snprintf(err, err_len, "%s: read error", path);
        rc = 1;
    } else if (!header) {
        snprintf(err, err_len, "%s:1: empty file, expected the header '%s'", path, in_header);
        rc = 2;
    } else if (n == 0) {
        snprintf(err, err_len, "%s:%ld: no data rows after the header", path, lineno + 1);
        rc = 2;
    }
out:
    fclose(f);
    if (rc != 0) {
        free(rows);
        return rc;
    }
    *rows_out = rows;
    *n_out = n;
    return 0;
}

static void write_row(FILE *f, double t, const plant_t *p)
{
    plant_state_t s;
    plant_get_state(p, &s);
    fprintf(f, "%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n", t, s.x_m, s.y_m, s.theta_rad,
            s.v_m_s, s.omega_rad_s, s.speed_rad_s[PLANT_SIDE_LEFT], s.speed_rad_s[PLANT_SIDE_RIGHT],
            s.current_a[PLANT_SIDE_LEFT], s.current_a[PLANT_SIDE_RIGHT]);
}

/* Advance from t0 to t1 (ns) with the voltages held, in equal steps of <= 1 ms.
 * Time is kept in integer nanoseconds so that every regular sample interval
 * has the very same length (the plant caches its coefficients per step length). */
static void advance(plant_t *p, int64_t t0_ns, int64_t t1_ns, double el, double er)
{
    const int64_t span = t1_ns - t0_ns;
    if (span <= 0)
        return;
    const int64_t steps = (span + OPENLOOP_STEP_MAX_NS - 1) / OPENLOOP_STEP_MAX_NS;
    const int64_t base = span / steps, extra = span % steps;
    /* `extra` steps of base + 1 ns, the rest of base ns: at most two lengths */
    for (int64_t k = 0; k < steps; k++)
        plant_step(p, el, er, (double)(base + (k < extra ? 1 : 0)) * 1e-9);
}

int openloop_run_files(const char *in_path, const char *out_path, double sample_period_s,
                       const robot_t *r, char *err, size_t err_len)
{
    if (err_len > 0)
        err[0] = '\0';
    const double period_ns_d = sample_period_s * 1e9;
    if (!(period_ns_d >= 1.0) || period_ns_d > 9.0e15) {
        snprintf(err, err_len, "--sample-period: must be between 1 ns and 9e6 s, got %g", sample_period_s);
        return 2;
    }
    const int64_t period_ns = llround(period_ns_d);
    row_t *rows = NULL;
    size_t n = 0;
    int rc = read_rows(in_path, &rows, &n, err, err_len);
    if (rc != 0)
        return rc;
    FILE *out = fopen(out_path, "w");
    if (out == NULL) {
        snprintf(err, err_len, "--out %s: cannot open for writing: %s", out_path, strerror(errno));
        free(rows);
        return 2;
    }
    plant_t plant;
    plant_init(&plant, r);
    fputs(out_header, out);

    /* rows[seg] applies on [t_ns(seg), t_ns(seg + 1)); samples at k * period <= t_end */
    const int64_t t_end_ns = rows[n - 1].t_ns;
    int64_t t = 0;
    size_t seg = 0;
    write_row(out, 0.0, &plant);
    for (int64_t ts = period_ns; ts <= t_end_ns; ts += period_ns) {
        while (seg + 1 < n && rows[seg + 1].t_ns <= ts) {
            advance(&plant, t, rows[seg + 1].t_ns, rows[seg].left_v, rows[seg].right_v);
            t = rows[seg + 1].t_ns;
            seg++;
        }
        advance(&plant, t, ts, rows[seg].left_v, rows[seg].right_v);
        t = ts;
        write_row(out, (double)ts * 1e-9, &plant);
    }
    free(rows);
    if (ferror(out) != 0) {
        fclose(out);
        snprintf(err, err_len, "%s: write error", out_path);
        return 1;
    }
    if (fclose(out) != 0) {
        snprintf(err, err_len, "%s: write error: %s", out_path, strerror(errno));
        return 1;
    }
    return 0;
}

int openloop_run(const sim_opts_t *o, const robot_t *r)
{
    char err[512];
    int rc = openloop_run_files(o->open_loop_in, o->open_loop_out, o->sample_period_s, r, err, sizeof err);
    if (rc != 0)
        fprintf(stderr, "ddrive-sim: %s\n", err);
    return rc;
}
