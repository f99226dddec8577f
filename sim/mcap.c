/* mcap.c - MCAP writer and reader (see mcap.h). Integers are little-endian. */
#include "mcap.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <zstd.h>

static const uint8_t MAGIC[8] = { 0x89, 'M', 'C', 'A', 'P', 0x30, '\r', '\n' };

enum {
    OP_HEADER = 0x01, OP_FOOTER = 0x02, OP_SCHEMA = 0x03, OP_CHANNEL = 0x04, OP_MESSAGE = 0x05,
    OP_CHUNK = 0x06, OP_CHUNK_INDEX = 0x08, OP_STATISTICS = 0x0B, OP_SUMMARY_OFFSET = 0x0E,
    OP_DATA_END = 0x0F,
};

bool mcap_is_path(const char *path)
{
    size_t n = strlen(path);
    return n >= 5 && strcasecmp(path + n - 5, ".mcap") == 0;
}

/* ------------------------------------------------------------------ writer */

/* A record's content, built before it is written (its length goes first). */
typedef mcap_buf_t buf_t;

static void put(buf_t *b, const void *src, size_t n)
{
    if (b->failed)
        return;
    if (b->len + n > b->cap) {
        size_t cap = b->cap ? b->cap : 256;
        while (cap < b->len + n)
            cap *= 2;
        uint8_t *np = realloc(b->p, cap);
        if (!np) {
            b->failed = true;
            return;
        }
        b->p = np;
        b->cap = cap;
    }
    if (n && src) /* NULL: room only, filled by the caller */
        memcpy(b->p + b->len, src, n);
    b->len += n;
}

static void put_le(buf_t *b, uint64_t v, unsigned bytes)
{
    uint8_t le[8];
    for (unsigned i = 0; i < bytes; i++)
        le[i] = (uint8_t)(v >> (8 * i));
    put(b, le, bytes);
}

static void put_str(buf_t *b, const char *s)
{
    size_t n = strlen(s);
    put_le(b, n, 4);
    put(b, s, n);
}

static void emit(mcap_writer_t *w, const void *p, size_t n)
{
    if (n && fwrite(p, 1, n, w->f) != n)
        w->failed = true;
    w->pos += n;
}

/* opcode, content length, content */
static void emit_record(mcap_writer_t *w, uint8_t op, buf_t *b)
{
    if (b->failed) {
        w->failed = true;
        return;
    }
    uint8_t head[9] = { op };
    for (unsigned i = 0; i < 8; i++)
        head[1 + i] = (uint8_t)((uint64_t)b->len >> (8 * i));
    emit(w, head, sizeof head);
    emit(w, b->p, b->len);
}

static char *dup(mcap_writer_t *w, const char *s, size_t n)
{
    char *d = malloc(n + 1);
    if (!d) {
        w->failed = true;
        return NULL;
    }
    memcpy(d, s, n);
    d[n] = '\0';
    return d;
}

static void schema_record(mcap_writer_t *w, uint16_t id, buf_t *b)
{
    const mcap_schema_rec_t *s = &w->schemas[id - 1];
    b->len = 0;
    put_le(b, id, 2);
    put_str(b, s->name);
    put_str(b, s->encoding);
    put_le(b, s->len, 4);
    put(b, s->data, s->len);
    emit_record(w, OP_SCHEMA, b);
}

static void channel_record(mcap_writer_t *w, uint16_t id, buf_t *b)
{
    const mcap_channel_rec_t *c = &w->channels[id];
    b->len = 0;
    put_le(b, id, 2);
    put_le(b, c->schema_id, 2);
    put_str(b, c->topic);
    put_str(b, c->encoding);
    put_le(b, 0, 4); /* metadata: an empty map */
    emit_record(w, OP_CHANNEL, b);
}

void mcap_open(mcap_writer_t *w, FILE *f, const char *profile, const char *library, bool zstd)
{
    memset(w, 0, sizeof *w);
    w->f = f;
    w->zstd = zstd;
    emit(w, MAGIC, sizeof MAGIC);
    buf_t b = { 0 };
    put_str(&b, profile);
    put_str(&b, library);
    emit_record(w, OP_HEADER, &b);
    free(b.p);
}

uint16_t mcap_schema(mcap_writer_t *w, const char *name, const char *encoding, const char *data, size_t len)
{
    if (w->schema_count == MCAP_MAX_SCHEMAS)
        return 0;
    mcap_schema_rec_t *s = &w->schemas[w->schema_count];
    s->name = dup(w, name, strlen(name));
    s->encoding = dup(w, encoding, strlen(encoding));
    s->data = dup(w, data, len);
    s->len = len;
    if (!s->name || !s->encoding || !s->data)
        return 0;
    uint16_t id = ++w->schema_count;
    buf_t b = { 0 };
    schema_record(w, id, &b);
    free(b.p);
    return id;
}

uint16_t mcap_channel(mcap_writer_t *w, uint16_t schema_id, const char *topic, const char *encoding)
{
    if (w->channel_count == MCAP_MAX_CHANNELS)
        return UINT16_MAX;
    mcap_channel_rec_t *c = &w->channels[w->channel_count];
    c->schema_id = schema_id;
    c->topic = dup(w, topic, strlen(topic));
    c->encoding = dup(w, encoding, strlen(encoding));
    if (!c->topic || !c->encoding)
        return UINT16_MAX;
    uint16_t id = w->channel_count++;
    buf_t b = { 0 };
    channel_record(w, id, &b);
    free(b.p);
    return id;
}

/* The open chunk, compressed, as a Chunk record. */
static void flush_chunk(mcap_writer_t *w)
{
    if (w->chunk.len == 0)
        return;
    if (w->chunk.failed) {
        w->failed = true;
        return;
    }
    if (w->chunk_count == w->chunk_cap) {
        size_t cap = w->chunk_cap ? w->chunk_cap * 2 : 64;
        mcap_chunk_rec_t *nc = realloc(w->chunks, cap * sizeof *nc);
        if (!nc) {
            w->failed = true;
            return;
        }
        w->chunks = nc;
        w->chunk_cap = cap;
    }
    buf_t b = { 0 };
    put_le(&b, w->chunk_start_ns, 8);
    put_le(&b, w->chunk_end_ns, 8);
    put_le(&b, w->chunk.len, 8);
    put_le(&b, 0, 4); /* uncompressed CRC: not computed */
    put_str(&b, "zstd");
    const size_t head = b.len + 8, bound = ZSTD_compressBound(w->chunk.len);
    put(&b, NULL, 8 + bound); /* room for the records' length and the compressed records */
    if (b.failed) {
        free(b.p);
        w->failed = true;
        return;
    }
    size_t n = ZSTD_compress(b.p + head, bound, w->chunk.p, w->chunk.len, 1);
    if (ZSTD_isError(n)) {
        free(b.p);
        w->failed = true;
        return;
    }
    for (unsigned i = 0; i < 8; i++)
        b.p[head - 8 + i] = (uint8_t)((uint64_t)n >> (8 * i));
    b.len = head + n;
    mcap_chunk_rec_t *c = &w->chunks[w->chunk_count++];
    *c = (mcap_chunk_rec_t){ .offset = w->pos, .length = 9 + b.len, .start_ns = w->chunk_start_ns,
                             .end_ns = w->chunk_end_ns, .compressed = n, .uncompressed = w->chunk.len };
    emit_record(w, OP_CHUNK, &b);
    free(b.p);
    w->chunk.len = 0;
}

void mcap_message(mcap_writer_t *w, uint16_t channel, uint64_t t_ns, const void *data, size_t len)
{
    if (channel >= w->channel_count)
        return;
    mcap_channel_rec_t *c = &w->channels[channel];
    /* fixed part: opcode, length, channel id, sequence, log time, publish time */
    uint8_t head[1 + 8 + 2 + 4 + 8 + 8];
    const uint64_t n = 2 + 4 + 8 + 8 + (uint64_t)len;
    size_t k = 0;
    head[k++] = OP_MESSAGE;
    for (unsigned i = 0; i < 8; i++)
        head[k++] = (uint8_t)(n >> (8 * i));
    for (unsigned i = 0; i < 2; i++)
        head[k++] = (uint8_t)(channel >> (8 * i));
    for (unsigned i = 0; i < 4; i++)
        head[k++] = (uint8_t)(c->seq >> (8 * i));
    for (unsigned t = 0; t < 2; t++)
        for (unsigned i = 0; i < 8; i++)
            head[k++] = (uint8_t)(t_ns >> (8 * i));
    if (w->zstd) {
        if (w->chunk.len == 0 || t_ns < w->chunk_start_ns)
            w->chunk_start_ns = t_ns;
        if (w->chunk.len == 0 || t_ns > w->chunk_end_ns)
            w->chunk_end_ns = t_ns;
        put(&w->chunk, head, k);
        put(&w->chunk, data, len);
        if (w->chunk.len >= MCAP_CHUNK_SIZE)
            flush_chunk(w);
    } else {
        emit(w, head, k);
        emit(w, data, len);
    }
    c->seq++;
    c->count++;
    if (w->messages == 0 || t_ns < w->start_ns)
        w->start_ns = t_ns;
    if (w->messages == 0 || t_ns > w->end_ns)
        w->end_ns = t_ns;
    w->messages++;
}

bool mcap_close(mcap_writer_t *w)
{
    flush_chunk(w);
    buf_t b = { 0 };
    put_le(&b, 0, 4); /* data section CRC: not computed */
    emit_record(w, OP_DATA_END, &b);

    const uint64_t summary_start = w->pos;
    const uint64_t schemas_at = w->pos;
    for (uint16_t id = 1; id <= w->schema_count; id++)
        schema_record(w, id, &b);
    const uint64_t channels_at = w->pos;
    for (uint16_t id = 0; id < w->channel_count; id++)
        channel_record(w, id, &b);
    const uint64_t stats_at = w->pos;
    b.len = 0;
    put_le(&b, w->messages, 8);
    put_le(&b, w->schema_count, 2);
    put_le(&b, w->channel_count, 4);
    put_le(&b, 0, 4); /* attachments */
    put_le(&b, 0, 4); /* metadata */
    put_le(&b, w->chunk_count, 4);
    put_le(&b, w->start_ns, 8);
    put_le(&b, w->end_ns, 8);
    put_le(&b, (uint64_t)w->channel_count * 10u, 4); /* map<uint16, uint64>, in bytes */
    for (uint16_t id = 0; id < w->channel_count; id++) {
        put_le(&b, id, 2);
        put_le(&b, w->channels[id].count, 8);
    }
    emit_record(w, OP_STATISTICS, &b);
    const uint64_t index_at = w->pos;
    for (size_t i = 0; i < w->chunk_count; i++) {
        const mcap_chunk_rec_t *c = &w->chunks[i];
        b.len = 0;
        put_le(&b, c->start_ns, 8);
        put_le(&b, c->end_ns, 8);
        put_le(&b, c->offset, 8);
        put_le(&b, c->length, 8);
        put_le(&b, 0, 4); /* message index offsets: none written */
        put_le(&b, 0, 8); /* message index length */
        put_str(&b, "zstd");
        put_le(&b, c->compressed, 8);
        put_le(&b, c->uncompressed, 8);
        emit_record(w, OP_CHUNK_INDEX, &b);
    }
    const uint64_t offsets_at = w->pos;
    const struct { uint8_t op; uint64_t at, end; } groups[] = {
        { OP_SCHEMA, schemas_at, channels_at },
        { OP_CHANNEL, channels_at, stats_at },
        { OP_STATISTICS, stats_at, index_at },
        { OP_CHUNK_INDEX, index_at, offsets_at },
    };
    for (size_t i = 0; i < sizeof groups / sizeof groups[0]; i++) {
        if (groups[i].end == groups[i].at)
            continue;
        b.len = 0;
        put_le(&b, groups[i].op, 1);
        put_le(&b, groups[i].at, 8);
        put_le(&b, groups[i].end - groups[i].at, 8);
        emit_record(w, OP_SUMMARY_OFFSET, &b);
    }
    b.len = 0;
    put_le(&b, summary_start, 8);
    put_le(&b, offsets_at, 8);
    put_le(&b, 0, 4); /* summary CRC: not computed */
    emit_record(w, OP_FOOTER, &b);
    emit(w, MAGIC, sizeof MAGIC);
    free(b.p);

    for (uint16_t i = 0; i < w->schema_count; i++) {
        free(w->schemas[i].name);
        free(w->schemas[i].encoding);
        free(w->schemas[i].data);
    }
    for (uint16_t i = 0; i < w->channel_count; i++) {
        free(w->channels[i].topic);
        free(w->channels[i].encoding);
    }
    w->schema_count = w->channel_count = 0;
    free(w->chunk.p);
    free(w->chunks);
    w->chunk.p = NULL;
    w->chunks = NULL;
    if (fflush(w->f) != 0)
        w->failed = true;
    return !w->failed;
}

/* ------------------------------------------------------------------ reader */

typedef struct {
    const uint8_t *p;
    size_t len, at;
    bool bad;
} cur_t;

static uint64_t get_le(cur_t *c, unsigned bytes)
{
    if (c->bad || c->len - c->at < bytes) {
        c->bad = true;
        return 0;
    }
    uint64_t v = 0;
    for (unsigned i = 0; i < bytes; i++)
        v |= (uint64_t)c->p[c->at + i] << (8 * i);
    c->at += bytes;
    return v;
}

/* A length-prefixed string: its bytes (not terminated) and length. */
static const uint8_t *get_str(cur_t *c, size_t *n)
{
    uint64_t len = get_le(c, 4);
    if (c->bad || c->len - c->at < len) {
        c->bad = true;
        return NULL;
    }
    const uint8_t *s = c->p + c->at;
    c->at += (size_t)len;
    *n = (size_t)len;
    return s;
}

typedef struct {
    const char *topic;
    mcap_message_fn fn;
    void *ctx;
    bool *found;
    bool wanted[65536];       /* channel ids of the topic */
    bool data_end;            /* DataEnd or Footer reached */
    char *err;
    size_t err_len;
} reader_t;

static bool read_records(reader_t *r, const uint8_t *p, size_t len, bool top);

static bool read_chunk(reader_t *r, cur_t *c)
{
    (void)get_le(c, 8); /* message start time */
    (void)get_le(c, 8); /* message end time */
    uint64_t size = get_le(c, 8);
    (void)get_le(c, 4); /* uncompressed CRC: not checked */
    size_t clen = 0;
    const uint8_t *comp = get_str(c, &clen);
    uint64_t rlen = get_le(c, 8);
    if (c->bad || c->len - c->at < rlen) {
        snprintf(r->err, r->err_len, "a chunk record does not parse");
        return false;
    }
    const uint8_t *records = c->p + c->at;
    if (clen == 0) {
        if (size != rlen) {
            snprintf(r->err, r->err_len, "an uncompressed chunk's size is wrong");
            return false;
        }
        return read_records(r, records, (size_t)rlen, false);
    }
    if (clen == 4 && memcmp(comp, "zstd", 4) == 0) {
        /* writers cut chunks at a few MiB; a larger size is a damaged file, not a buffer to
         * allocate (nor one more than 4096 times the compressed bytes) */
        unsigned long long frame = ZSTD_getFrameContentSize(records, (size_t)rlen);
        if (size > MCAP_CHUNK_MAX || size > rlen * 4096u + 4096u ||
            (frame != ZSTD_CONTENTSIZE_UNKNOWN && frame != size)) {
            snprintf(r->err, r->err_len, "a zstd chunk's size is wrong (or above %u MiB)", MCAP_CHUNK_MAX >> 20);
            return false;
        }
        uint8_t *out = malloc(size ? (size_t)size : 1u);
        if (!out) {
            snprintf(r->err, r->err_len, "out of memory");
            return false;
        }
        size_t got = ZSTD_decompress(out, (size_t)size, records, (size_t)rlen);
        bool ok;
        if (ZSTD_isError(got) || got != size) {
            snprintf(r->err, r->err_len, "a zstd chunk does not decompress (%s)",
                     ZSTD_isError(got) ? ZSTD_getErrorName(got) : "short");
            ok = false;
        } else {
            ok = read_records(r, out, got, false);
        }
        free(out);
        return ok;
    }
    char name[17]; /* the file's text, printable only: the error stays one line */
    size_t k = 0;
    for (; k < clen && k < sizeof name - 1; k++)
        name[k] = comp[k] >= 0x20 && comp[k] < 0x7F ? (char)comp[k] : '?';
    name[k] = '\0';
    snprintf(r->err, r->err_len, "chunk compression '%s' is not supported (zstd or none: docs/foxglove.md)", name);
    return false;
}

static bool read_records(reader_t *r, const uint8_t *p, size_t len, bool top)
{
    cur_t c = { .p = p, .len = len };
    while (c.at < c.len) {
        if (c.len - c.at < 9) {
            snprintf(r->err, r->err_len, "truncated (a record header is cut off)");
            return false;
        }
        uint8_t op = p[c.at++];
        uint64_t n = get_le(&c, 8);
        if (n > c.len - c.at) {
            snprintf(r->err, r->err_len, "truncated (a record of %llu bytes runs past the end)",
                     (unsigned long long)n);
            return false;
        }
        cur_t rec = { .p = p + c.at, .len = (size_t)n };
        c.at += (size_t)n;
        if (op == OP_CHANNEL) {
            uint16_t id = (uint16_t)get_le(&rec, 2);
            (void)get_le(&rec, 2);
            size_t tn = 0, en = 0;
            const uint8_t *topic = get_str(&rec, &tn);
            const uint8_t *enc = get_str(&rec, &en);
            if (rec.bad) {
                snprintf(r->err, r->err_len, "a channel record does not parse");
                return false;
            }
            if (tn == strlen(r->topic) && memcmp(topic, r->topic, tn) == 0) {
                if (en != 4 || memcmp(enc, "json", 4) != 0) {
                    snprintf(r->err, r->err_len, "channel %s is not JSON-encoded", r->topic);
                    return false;
                }
                r->wanted[id] = true;
                *r->found = true;
            }
        } else if (op == OP_MESSAGE) {
            uint16_t id = (uint16_t)get_le(&rec, 2);
            (void)get_le(&rec, 4);
            uint64_t t = get_le(&rec, 8);
            (void)get_le(&rec, 8);
            if (rec.bad) {
                snprintf(r->err, r->err_len, "a message record does not parse");
                return false;
            }
            if (r->wanted[id] && !r->fn(r->ctx, t, rec.p + rec.at, rec.len - rec.at, r->err, r->err_len))
                return false;
        } else if (op == OP_CHUNK && top) {
            if (!read_chunk(r, &rec))
                return false;
        } else if (top && (op == OP_DATA_END || op == OP_FOOTER)) {
            r->data_end = true;
            return true;
        }
        /* any other record (Schema, indexes, attachments, metadata ...) is not needed */
    }
    return true;
}

bool mcap_read_topic(const char *path, const char *topic, mcap_message_fn fn, void *ctx, bool *found,
                     char *err, size_t err_len)
{
    *found = false;
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(err, err_len, "%s", strerror(errno));
        return false;
    }
    uint8_t *p = NULL;
    size_t len = 0, cap = 0;
    bool ok = true;
    for (;;) {
        if (len == cap) {
            cap = cap ? cap * 2 : 1u << 16;
            uint8_t *np = realloc(p, cap);
            if (!np) {
                snprintf(err, err_len, "out of memory");
                ok = false;
                break;
            }
            p = np;
        }
        size_t got = fread(p + len, 1, cap - len, f);
        len += got;
        if (got == 0)
            break;
    }
    if (ok && ferror(f)) {
        snprintf(err, err_len, "read error");
        ok = false;
    }
    fclose(f);
    if (ok)
        ok = mcap_read_mem(p, len, topic, fn, ctx, found, err, err_len);
    free(p);
    return ok;
}

bool mcap_read_mem(const uint8_t *p, size_t len, const char *topic, mcap_message_fn fn, void *ctx, bool *found,
                   char *err, size_t err_len)
{
    *found = false;
    bool ok = true;
    reader_t *r = calloc(1, sizeof *r);
    if (!r) {
        snprintf(err, err_len, "out of memory");
        ok = false;
    }
    if (ok && (len < sizeof MAGIC || memcmp(p, MAGIC, sizeof MAGIC) != 0)) {
        snprintf(err, err_len, "not an MCAP file (no MCAP magic at its start)");
        ok = false;
    }
    if (ok) {
        r->topic = topic;
        r->fn = fn;
        r->ctx = ctx;
        r->found = found;
        r->err = err;
        r->err_len = err_len;
        ok = read_records(r, p + sizeof MAGIC, len - sizeof MAGIC, true);
        if (ok && !r->data_end) {
            snprintf(err, err_len, "truncated (it ends before its DataEnd record)");
            ok = false;
        }
        if (ok && (len < 2 * sizeof MAGIC || memcmp(p + len - sizeof MAGIC, MAGIC, sizeof MAGIC) != 0)) {
            snprintf(err, err_len, "truncated (no MCAP magic at its end)");
            ok = false;
        }
    }
    free(r);
    return ok;
}
