/* test_socketcand.c - the socketcand line parser and frame text (sim/socketcand.c), as
 * linux-can/socketcand's doc/protocol.md and python-can's client write and read them. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "socketcand.h"

static sockcand_cmd_t parse(const char *s)
{
    sockcand_cmd_t c;
    sockcand_parse(s, strlen(s), &c);
    return c;
}

static void test_send_as_python_can_writes_it(void **state)
{
    (void)state;
    /* python-can: id %03X, dlc %X, bytes lower-case unpadded hex */
    sockcand_cmd_t c = parse(" send 1AAAAAAA 2 1 f1 ");
    assert_int_equal(c.kind, SOCKCAND_CMD_SEND);
    assert_true(c.extended);
    assert_int_equal(c.id, 0x1AAAAAAAu);
    assert_int_equal(c.dlc, 2);
    assert_int_equal(c.data[0], 0x01);
    assert_int_equal(c.data[1], 0xF1);
    c = parse("send 123 0");
    assert_int_equal(c.kind, SOCKCAND_CMD_SEND);
    assert_false(c.extended);
    assert_int_equal(c.id, 0x123);
    assert_int_equal(c.dlc, 0);
}

static void test_bad_send_says_why(void **state)
{
    (void)state;
    static const char *const bad[] = { "send", "send 800 0", "send 1234 0", "send 123 9",
                                       "send 123 2 1", "send 123 1 1 2", "send 123 1 123",
                                       "send 123 1 g", "send 3FFFFFFFF 0", "send 123 x" };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        sockcand_cmd_t c = parse(bad[i]);
        assert_int_equal(c.kind, SOCKCAND_CMD_BAD);
        assert_non_null(c.why);
    }
}

static void test_words_of_the_protocol(void **state)
{
    (void)state;
    assert_int_equal(parse("open vcan0").kind, SOCKCAND_CMD_OPEN);
    assert_string_equal(parse("open vcan0").name, "vcan0");
    assert_int_equal(parse("open 12345678901234567").kind, SOCKCAND_CMD_BAD); /* > 16 */
    assert_int_equal(parse("open a b").kind, SOCKCAND_CMD_BAD);
    assert_int_equal(parse("rawmode").kind, SOCKCAND_CMD_RAWMODE);
    assert_int_equal(parse("rawmode x").kind, SOCKCAND_CMD_BAD);
    assert_int_equal(parse("bcmmode").kind, SOCKCAND_CMD_BCMMODE);
    assert_int_equal(parse("echo").kind, SOCKCAND_CMD_ECHO);
    assert_int_equal(parse("hi").kind, SOCKCAND_CMD_HI);
    assert_int_equal(parse("ok").kind, SOCKCAND_CMD_OK);
    assert_int_equal(parse("error could not open bus").kind, SOCKCAND_CMD_ERROR);
    assert_int_equal(parse("subscribe 0 0 123").kind, SOCKCAND_CMD_UNKNOWN);
    assert_int_equal(parse("").kind, SOCKCAND_CMD_BAD);
    assert_int_equal(parse("bogus").kind, SOCKCAND_CMD_BAD);
}

static void test_frame_text_round_trip(void **state)
{
    (void)state;
    char out[64];
    const uint8_t d[4] = { 0x1A, 0x22, 0x03, 0x44 };
    /* protocol.md's own example */
    size_t n = sockcand_format_frame(out, 0x123, false, 4, d, 23424242u);
    assert_string_equal(out, "< frame 123 23.424242 1A220344 >");
    assert_int_equal(n, strlen(out));
    sockcand_format_frame(out, 0x7A, false, 0, d, 0);
    assert_string_equal(out, "< frame 07A 0.000000  >"); /* socketcand's two spaces */
    sockcand_format_frame(out, 0x1FFFFFFF, true, 1, d, 1000001u);
    assert_string_equal(out, "< frame 1FFFFFFF 1.000001 1A >");
    /* what a joined simulator reads back */
    sockcand_cmd_t c;
    sockcand_format_frame(out, 0x123, false, 4, d, 23424242u);
    sockcand_parse(out + 1, strlen(out) - 2, &c);
    assert_int_equal(c.kind, SOCKCAND_CMD_FRAME);
    assert_int_equal(c.id, 0x123);
    assert_int_equal(c.dlc, 4);
    assert_memory_equal(c.data, d, 4);
    assert_int_equal(parse("frame 123 1.5 ABC").kind, SOCKCAND_CMD_BAD); /* odd hex */
    assert_int_equal(parse("frame 123 x 00").kind, SOCKCAND_CMD_BAD);
    assert_int_equal(parse("frame 07A 0.000000").kind, SOCKCAND_CMD_FRAME);
}

static void test_parser_never_reads_past_n(void **state)
{
    (void)state;
    /* "send 123 1 12" cut before its data byte: n excludes it, the buffer goes on */
    const char s[] = "send 123 1 12";
    sockcand_cmd_t c;
    sockcand_parse(s, strlen(s) - 3, &c);
    assert_int_equal(c.kind, SOCKCAND_CMD_BAD);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_send_as_python_can_writes_it),
        cmocka_unit_test(test_bad_send_says_why),
        cmocka_unit_test(test_words_of_the_protocol),
        cmocka_unit_test(test_frame_text_round_trip),
        cmocka_unit_test(test_parser_never_reads_past_n),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
