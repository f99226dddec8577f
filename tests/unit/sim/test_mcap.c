/* test_mcap.c - the MCAP writer and reader (sim/mcap.c) and --replay of an MCAP (sim/replay.c):
 * a file written reads back message for message; every truncation of it, a foreign file
 * and a file without /ddrive/can are one error each (under ASan: no read past a buffer). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "mcap.h"
#include "replay.h"

static char path[64], cut[64];

static int setup(void **state)
{
    (void)state;
    snprintf(path, sizeof path, "/tmp/ddrive-test-mcap-%d.mcap", (int)getpid());
    snprintf(cut, sizeof cut, "/tmp/ddrive-test-mcap-cut-%d.mcap", (int)getpid());
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    unlink(path);
    unlink(cut);
    return 0;
}

static const char *const frames[] = {
    "{\"id\":34,\"data\":\"010078\",\"direction\":\"rx\"}",
    "{\"id\":33,\"data\":\"020002000000\",\"direction\":\"tx\"}",
    "{\"direction\": \"rx\", \"data\": \"\", \"id\": 32}",
    "{\"id\":536870911,\"data\":\"00\",\"direction\":\"rx\"}", /* 29-bit: skipped */
    "{\"id\":36,\"data\":\"2c01f4010050\",\"direction\":\"rx\"}",
};
#define NFRAMES (sizeof frames / sizeof frames[0])

static bool zstd; /* the next file's messages in zstd chunks */

static int setup_zstd(void **state)
{
    zstd = true;
    return setup(state);
}

static int setup_plain(void **state)
{
    zstd = false;
    return setup(state);
}

/* A small ddrive recording at path: /ddrive/can and another channel. */
static size_t write_file(void)
{
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    mcap_writer_t w;
    mcap_open(&w, f, "", "test_mcap", zstd);
    uint16_t s = mcap_schema(&w, "ddrive.CanFrame", "jsonschema", "{}", 2);
    assert_int_equal(s, 1);
    uint16_t other = mcap_channel(&w, 0, "/other", "json");
    uint16_t raw = mcap_channel(&w, s, "/ddrive/can", "json");
    for (size_t i = 0; i < NFRAMES; i++) {
        mcap_message(&w, other, i * 1000000u, "{}", 2);
        mcap_message(&w, raw, 5000000u + i * 2500000u, frames[i], strlen(frames[i]));
    }
    assert_true(mcap_close(&w));
    long n = ftell(f);
    fclose(f);
    return (size_t)n;
}

typedef struct {
    size_t n;
    uint64_t t[16];
} seen_t;

static bool collect(void *ctx, uint64_t t, const uint8_t *data, size_t len, char *err, size_t err_len)
{
    (void)err;
    (void)err_len;
    seen_t *s = ctx;
    assert_true(s->n < NFRAMES);
    assert_int_equal(len, strlen(frames[s->n]));
    assert_memory_equal(data, frames[s->n], len);
    s->t[s->n++] = t;
    return true;
}

static void test_mcap_written_reads_back_in_order(void **state)
{
    (void)state;
    write_file();
    seen_t s = { 0 };
    bool found = false;
    char err[256];
    if (!mcap_read_topic(path, "/ddrive/can", collect, &s, &found, err, sizeof err))
        fail_msg("%s", err);
    assert_true(found);
    assert_int_equal(s.n, NFRAMES);
    assert_int_equal(s.t[1], 7500000u);
}

static void test_replay_of_mcap_takes_rx_frames_relative_to_the_first(void **state)
{
    (void)state;
    write_file();
    replay_t r;
    char err[256];
    if (!replay_load(&r, path, err, sizeof err))
        fail_msg("%s", err);
    assert_int_equal(r.count, 3); /* the tx frame out, the 29-bit one skipped */
    assert_int_equal(r.skipped, 1);
    assert_int_equal(r.frames[0].t_us, 0);
    assert_int_equal(r.frames[0].frame.id, 34);
    assert_int_equal(r.frames[0].frame.dlc, 3);
    assert_int_equal(r.frames[0].frame.data[2], 0x78);
    assert_int_equal(r.frames[1].t_us, 5000);
    assert_int_equal(r.frames[1].frame.id, 32);
    assert_int_equal(r.frames[1].frame.dlc, 0);
    assert_int_equal(r.frames[2].t_us, 10000);
    assert_int_equal(r.frames[2].frame.data[5], 0x50);
    replay_free(&r);
}

static void write_bytes(const char *p, const void *data, size_t n)
{
    FILE *f = fopen(p, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(data, 1, n, f), n);
    fclose(f);
}

static void test_every_truncation_is_an_error(void **state)
{
    (void)state;
    size_t n = write_file();
    uint8_t *all = malloc(n);
    assert_non_null(all);
    FILE *f = fopen(path, "rb");
    assert_int_equal(fread(all, 1, n, f), n);
    fclose(f);
    for (size_t k = 0; k < n; k++) {
        write_bytes(cut, all, k);
        replay_t r;
        char err[256] = "";
        if (replay_load(&r, cut, err, sizeof err))
            fail_msg("a file cut to %zu of %zu bytes loaded", k, n);
        assert_non_null(strstr(err, cut));
        assert_null(strchr(err, '\n'));
    }
    free(all);
}

static void test_foreign_and_channelless_files_are_errors(void **state)
{
    (void)state;
    replay_t r;
    char err[256];
    write_bytes(cut, "(0.0) vcan0 024#00\n", 19);
    assert_false(replay_load(&r, cut, err, sizeof err));
    assert_non_null(strstr(err, "not an MCAP file"));

    FILE *f = fopen(cut, "wb");
    mcap_writer_t w;
    mcap_open(&w, f, "", "test_mcap", zstd);
    uint16_t c = mcap_channel(&w, 0, "/x", "json");
    mcap_message(&w, c, 0, "{}", 2);
    assert_true(mcap_close(&w));
    fclose(f);
    assert_false(replay_load(&r, cut, err, sizeof err));
    assert_non_null(strstr(err, "no /ddrive/can channel"));

    f = fopen(cut, "wb");
    mcap_open(&w, f, "", "test_mcap", zstd);
    c = mcap_channel(&w, 0, "/ddrive/can", "json");
    mcap_message(&w, c, 0, "{\"id\":1,\"data\":\"0\",\"direction\":\"rx\"}", 36);
    assert_true(mcap_close(&w));
    fclose(f);
    assert_false(replay_load(&r, cut, err, sizeof err));
    assert_non_null(strstr(err, "\"data\" is not 0..8 bytes"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(test_mcap_written_reads_back_in_order, setup_plain, teardown),
        cmocka_unit_test_setup_teardown(test_mcap_written_reads_back_in_order, setup_zstd, teardown),
        cmocka_unit_test_setup_teardown(test_replay_of_mcap_takes_rx_frames_relative_to_the_first, setup_plain, teardown),
        cmocka_unit_test_setup_teardown(test_replay_of_mcap_takes_rx_frames_relative_to_the_first, setup_zstd, teardown),
        cmocka_unit_test_setup_teardown(test_every_truncation_is_an_error, setup_plain, teardown),
        cmocka_unit_test_setup_teardown(test_every_truncation_is_an_error, setup_zstd, teardown),
        cmocka_unit_test_setup_teardown(test_foreign_and_channelless_files_are_errors, setup_plain, teardown),
        cmocka_unit_test_setup_teardown(test_foreign_and_channelless_files_are_errors, setup_zstd, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
