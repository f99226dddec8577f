/* replay.c - candump -L log reader (see replay.h). */
#include "replay.h"

#include <ctype.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int hexval(int c)
{
    if (c >= '0' && c <= '9')
        return c - '0';
    c = tolower(c);
    if (c >= 'a' && c <= 'f')
        return c - 'a' + 10;
    return -1;
}

/* "(SECONDS.FRACTION)" -> microseconds, exactly (no floating point). */
static bool parse_time(const char *s, const char **end, uint64_t *t_us)
{
    if (*s != '(')
        return false;
    s++;
    uint64_t sec = 0, us = 0;
    int digits = 0;
    while (isdigit((unsigned char)*s)) {
        if (sec > (UINT64_MAX - 9) / 10 / 1000000u)
            return false;
        sec = sec * 10 + (uint64_t)(*s++ - '0');
        digits++;
    }
    if (digits == 0 || *s != '.')
        return false;
    s++;
    int frac = 0;
    while (isdigit((unsigned char)*s)) {
        if (frac < 6) {
            us = us * 10 + (uint64_t)(*s - '0');
            frac++;
        }
        s++;
    }
    if (frac == 0 || *s != ')')
        return false;
    while (frac < 6) {
        us *= 10;
        frac++;
    }
    *end = s + 1;
    *t_us = sec * 1000000u + us;
    return true;
}

/* Parse "ID#DATA" (classic) into f; returns 1 ok, 0 skip (extended/remote/FD), -1 malformed. */
static int parse_frame(const char *s, hal_can_frame_t *f, const char **why)
{
    const char *hash = strchr(s, '#');
    if (!hash) {
        *why = "expected ID#DATA";
        return -1;
    }
    size_t idlen = (size_t)(hash - s);
    uint32_t id = 0;
    for (size_t i = 0; i < idlen; i++) {
        int v = hexval((unsigned char)s[i]);
        if (v < 0) {
            *why = "identifier is not hexadecimal";
            return -1;
        }
        id = id * 16 + (uint32_t)v;
    }
    if (idlen == 8)
        return 0; /* 29-bit */
    if (idlen != 3 || id > 0x7FF) {
        *why = "identifier must be 3 hex digits (11-bit) or 8 (29-bit)";
        return -1;
    }
    const char *d = hash + 1;
    if (*d == '#' || *d == 'R' || *d == 'r')
        return 0; /* CAN FD or remote */
    size_t n = 0;
    memset(f, 0, sizeof *f);
    while (*d && !isspace((unsigned char)*d)) {
        if (*d == '.') { /* candump's optional byte separator */
            d++;
            continue;
        }
        int hi = hexval((unsigned char)d[0]);
        int lo = hi < 0 ? -1 : hexval((unsigned char)d[1]);
        if (hi < 0 || lo < 0) {
            *why = "data is not whole hexadecimal bytes";
            return -1;
        }
        if (n == 8) {
            *why = "more than 8 data bytes";
            return -1;
        }
        f->data[n++] = (uint8_t)(hi * 16 + lo);
        d += 2;
    }
    f->id = (uint16_t)id;
    f->dlc = (uint8_t)n;
    return 1;
}

bool replay_load(replay_t *r, const char *path, char *err, size_t err_len)
{
    memset(r, 0, sizeof *r);
    FILE *fp = fopen(path, "r");
    if (!fp) {
        snprintf(err, err_len, "%s: %s", path, strerror(errno));
        return false;
    }
    char line[512];
    size_t cap = 0;
    unsigned lineno = 0;
    uint64_t first = 0, prev = 0;
    bool have_first = false;
    while (fgets(line, sizeof line, fp)) {
        lineno++;
        size_t len = strlen(line);
        if (len == sizeof line - 1 && line[len - 1] != '\n') {
            snprintf(err, err_len, "%s:%u: line too long", path, lineno);
            goto err;
        }
        const char *s = line;
        while (isspace((unsigned char)*s))
            s++;
        if (*s == '\0')
            continue;
        uint64_t t;
        if (!parse_time(s, &s, &t)) {
            snprintf(err, err_len, "%s:%u: expected a timestamp like (1700000000.123456)", path, lineno);
            goto err;
        }
        while (*s == ' ' || *s == '\t')
            s++;
        const char *ifend = s;
        while (*ifend && !isspace((unsigned char)*ifend))
            ifend++;
        if (ifend == s) {
            snprintf(err, err_len, "%s:%u: expected an interface name after the timestamp", path, lineno);
            goto err;
        }
        s = ifend;
        while (*s == ' ' || *s == '\t')
            s++;
        hal_can_frame_t f;
        const char *why = "";
        int k = parse_frame(s, &f, &why);
        if (k < 0) {
            snprintf(err, err_len, "%s:%u: %s", path, lineno, why);
            goto err;
        }
        if (have_first && t < prev) {
            snprintf(err, err_len, "%s:%u: timestamp goes backwards", path, lineno);
            goto err;
        }
        if (!have_first) {
            first = t;
            have_first = true;
        }
        prev = t;
        if (k == 0) {
            r->skipped++;
            continue;
        }
        if (r->count == cap) {
            cap = cap ? cap * 2 : 256;
            replay_frame_t *nf = realloc(r->frames, cap * sizeof *nf);
            if (!nf) {
                snprintf(err, err_len, "%s: out of memory", path);
                goto err;
            }
            r->frames = nf;
        }
        r->frames[r->count].t_us = t - first;
        r->frames[r->count].frame = f;
        r->count++;
    }
    if (ferror(fp)) {
        snprintf(err, err_len, "%s: read error", path);
        goto err;
    }
    fclose(fp);
    return true;
err:
    fclose(fp);
    replay_free(r);
    return false;
}

const hal_can_frame_t *replay_next_due(replay_t *r, uint64_t t_us)
{
    if (r->next < r->count && r->frames[r->next].t_us <= t_us)
        return &r->frames[r->next++].frame;
    return NULL;
}

void replay_free(replay_t *r)
{
    free(r->frames);
    r->frames = NULL;
    r->count = r->next = 0;
}
