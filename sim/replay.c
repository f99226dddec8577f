/* replay.c - candump -L log reader (see replay.h). */
#include "replay.h"

#include <ctype.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mcap.h"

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

/* Room for one more frame. */
static bool grow(replay_t *r, size_t *cap)
{
    if (r->count < *cap)
        return true;
    size_t nc = *cap ? *cap * 2 : 256;
    replay_frame_t *nf = realloc(r->frames, nc * sizeof *nf);
    if (!nf)
        return false;
    r->frames = nf;
    *cap = nc;
    return true;
}

/* ------------------------------------------------------------------ MCAP */

typedef struct {
    replay_t *r;
    size_t cap;
    uint64_t first_us, prev_us;
    bool have_first;
    uint64_t index;     /* messages of the raw channel seen */
} mcap_ctx_t;

/* The value of "key" in a flat JSON object: its text (a string's without the quotes). */
static bool json_field(const char *s, size_t n, const char *key, const char **v, size_t *vn, bool *is_str)
{
    char pat[32];
    snprintf(pat, sizeof pat, "\"%s\"", key);
    size_t pl = strlen(pat);
    for (size_t i = 0; i + pl <= n; i++) {
        if (memcmp(s + i, pat, pl) != 0)
            continue;
        size_t k = i + pl;
        while (k < n && isspace((unsigned char)s[k]))
            k++;
        if (k == n || s[k] != ':')
            continue;
        k++;
        while (k < n && isspace((unsigned char)s[k]))
            k++;
        if (k < n && s[k] == '"') {
            size_t e = k + 1;
            while (e < n && s[e] != '"' && s[e] != '\\')
                e++;
            if (e == n || s[e] != '"')
                return false;
            *v = s + k + 1;
            *vn = e - k - 1;
            *is_str = true;
            return true;
        }
        size_t e = k;
        while (e < n && (isdigit((unsigned char)s[e]) || s[e] == '-'))
            e++;
        *v = s + k;
        *vn = e - k;
        *is_str = false;
        return e > k;
    }
    return false;
}

/* One /ddrive/can message: its rx frames are the replay's. */
static bool on_raw(void *ctx, uint64_t log_time_ns, const uint8_t *data, size_t len, char *err, size_t err_len)
{
    mcap_ctx_t *c = ctx;
    const char *s = (const char *)data;
    const char *v;
    size_t vn;
    bool str;
    c->index++;
    if (!json_field(s, len, "direction", &v, &vn, &str) || !str) {
        snprintf(err, err_len, "/ddrive/can message %llu: no \"direction\"", (unsigned long long)c->index);
        return false;
    }
    if (!(vn == 2 && memcmp(v, "rx", 2) == 0))
        return true;
    uint64_t id = 0;
    if (!json_field(s, len, "id", &v, &vn, &str) || str || vn == 0 || vn > 10 || v[0] == '-') {
        snprintf(err, err_len, "/ddrive/can message %llu: no integer \"id\"", (unsigned long long)c->index);
        return false;
    }
    for (size_t i = 0; i < vn; i++)
        id = id * 10 + (uint64_t)(v[i] - '0');
    if (!json_field(s, len, "data", &v, &vn, &str) || !str || vn % 2 || vn > 16) {
        snprintf(err, err_len, "/ddrive/can message %llu: \"data\" is not 0..8 bytes of hex",
                 (unsigned long long)c->index);
        return false;
    }
    hal_can_frame_t f;
    memset(&f, 0, sizeof f);
    for (size_t i = 0; i < vn / 2; i++) {
        int hi = hexval((unsigned char)v[2 * i]), lo = hexval((unsigned char)v[2 * i + 1]);
        if (hi < 0 || lo < 0) {
            snprintf(err, err_len, "/ddrive/can message %llu: \"data\" is not hexadecimal",
                     (unsigned long long)c->index);
            return false;
        }
        f.data[i] = (uint8_t)(hi * 16 + lo);
    }
    const uint64_t t = (log_time_ns + 500u) / 1000u; /* to the log's microseconds */
    if (c->have_first && t < c->prev_us) {
        snprintf(err, err_len, "/ddrive/can message %llu: log time goes backwards", (unsigned long long)c->index);
        return false;
    }
    if (!c->have_first) {
        c->first_us = t;
        c->have_first = true;
    }
    c->prev_us = t;
    if (id > 0x7FF) { /* 29-bit: not replayed, as in a candump log */
        c->r->skipped++;
        return true;
    }
    f.id = (uint16_t)id;
    f.dlc = (uint8_t)(vn / 2);
    if (!grow(c->r, &c->cap)) {
        snprintf(err, err_len, "out of memory");
        return false;
    }
    c->r->frames[c->r->count].t_us = t - c->first_us;
    c->r->frames[c->r->count].frame = f;
    c->r->count++;
    return true;
}

static bool load_mcap(replay_t *r, const char *path, char *err, size_t err_len)
{
    mcap_ctx_t c = { .r = r };
    bool found = false;
    char why[256];
    if (!mcap_read_topic(path, "/ddrive/can", on_raw, &c, &found, why, sizeof why)) {
        snprintf(err, err_len, "%s: %s", path, why);
        replay_free(r);
        return false;
    }
    if (!found) {
        snprintf(err, err_len, "%s: no /ddrive/can channel: not a ddrive recording "
                 "(write one with `ddrive record FILE.mcap` or `ddrive-sim --log FILE.mcap`)", path);
        replay_free(r);
        return false;
    }
    return true;
}

/* ------------------------------------------------------------------ candump */

bool replay_load(replay_t *r, const char *path, char *err, size_t err_len)
{
    memset(r, 0, sizeof *r);
    if (mcap_is_path(path))
        return load_mcap(r, path, err, err_len);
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
        if (!grow(r, &cap)) {
            snprintf(err, err_len, "%s: out of memory", path);
            goto err;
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
