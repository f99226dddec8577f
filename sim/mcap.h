/*
 * mcap.h - a small MCAP writer and reader (https://mcap.dev/spec), for
 * `ddrive-sim --log FILE.mcap` (sim/mcaplog.h) and `--replay FILE.mcap` (sim/replay.h).
 *
 * The writer writes a file in one pass:
 *   magic, Header, then Schema and Channel records (outside chunks) as they are first
 *   used, Message records (in zstd Chunks of about MCAP_CHUNK_SIZE uncompressed bytes,
 *   or unchunked), DataEnd; a summary section (every Schema and Channel again, one
 *   Statistics record, a ChunkIndex per chunk), a summary offset section (one
 *   SummaryOffset per group), Footer, magic. No CRCs (0: "not computed", as the spec
 *   allows), no MessageIndex records (a chunk index's message index map is empty).
 * The reader walks the data section in file order: top-level records and the records
 * of Chunks, uncompressed or zstd-compressed (libzstd); an lz4 chunk is refused
 * with a clear message. It gives the messages of one topic, in file order.
 */
#ifndef DDRIVE_SIM_MCAP_H
#define DDRIVE_SIM_MCAP_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#define MCAP_MAX_SCHEMAS 64
#define MCAP_MAX_CHANNELS 64
#define MCAP_CHUNK_SIZE (1u << 20)  /* the writer's chunks (uncompressed) */
#define MCAP_CHUNK_MAX (256u << 20)  /* the reader's limit on a chunk (uncompressed) */

typedef struct {
    char *name, *encoding;
    char *data;
    size_t len;
} mcap_schema_rec_t;

typedef struct {
    uint16_t schema_id;
    char *topic, *encoding;
    uint32_t seq;             /* the next message's sequence number */
    uint64_t count;           /* messages written */
} mcap_channel_rec_t;

typedef struct {
    uint64_t offset, length;  /* of the Chunk record */
    uint64_t start_ns, end_ns;
    uint64_t compressed, uncompressed;
} mcap_chunk_rec_t;

typedef struct {
    uint8_t *p;
    size_t len, cap;
    bool failed;
} mcap_buf_t;

typedef struct {
    FILE *f;
    bool zstd;                /* messages in zstd chunks (else unchunked) */
    mcap_buf_t chunk;         /* the open chunk's records, uncompressed */
    uint64_t chunk_start_ns, chunk_end_ns;
    mcap_chunk_rec_t *chunks; /* the chunks written, for their ChunkIndex records */
    size_t chunk_count, chunk_cap;
    uint64_t pos;             /* bytes written */
    bool failed;              /* a write or an allocation failed: mcap_close says so */
    mcap_schema_rec_t schemas[MCAP_MAX_SCHEMAS];      /* id = index + 1 */
    mcap_channel_rec_t channels[MCAP_MAX_CHANNELS];   /* id = index */
    uint16_t schema_count, channel_count;
    uint64_t messages, start_ns, end_ns;
} mcap_writer_t;

/* Start a file on f (opened for writing, binary): magic and Header; messages go in zstd
 * chunks when zstd is true. */
void mcap_open(mcap_writer_t *w, FILE *f, const char *profile, const char *library, bool zstd);

/* A Schema record (encoding e.g. "jsonschema"); its id (>= 1), 0 when the table is full. */
uint16_t mcap_schema(mcap_writer_t *w, const char *name, const char *encoding, const char *data, size_t len);

/* A Channel record on schema_id (0: none); its id, UINT16_MAX when the table is full. */
uint16_t mcap_channel(mcap_writer_t *w, uint16_t schema_id, const char *topic, const char *encoding);

/* A Message record on channel, log and publish time t_ns. */
void mcap_message(mcap_writer_t *w, uint16_t channel, uint64_t t_ns, const void *data, size_t len);

/* DataEnd, the summary, Footer, magic; frees the tables. Does not close f. Returns
 * false when any write failed (errno says why, if it was a write). */
bool mcap_close(mcap_writer_t *w);

/* True when path names an MCAP file (ends in .mcap, any case). */
bool mcap_is_path(const char *path);

/* One message of the topic read: return false (with a message in err) to stop. */
typedef bool (*mcap_message_fn)(void *ctx, uint64_t log_time_ns, const uint8_t *data, size_t len,
                                char *err, size_t err_len);

/* Read the MCAP at path and call fn for each message on a channel of `topic` in file
 * order. *found is set when such a channel exists. Returns false with "what is wrong"
 * in err (not an MCAP, truncated, a record that does not parse, a compression not
 * supported, or fn's own error). */
__attribute__((warn_unused_result))
bool mcap_read_topic(const char *path, const char *topic, mcap_message_fn fn, void *ctx, bool *found,
                     char *err, size_t err_len);

/* The same, of the file's len bytes at p. */
__attribute__((warn_unused_result))
bool mcap_read_mem(const uint8_t *p, size_t len, const char *topic, mcap_message_fn fn, void *ctx, bool *found,
                   char *err, size_t err_len);

#endif /* DDRIVE_SIM_MCAP_H */
