/*
 * gen_socketcand_seeds.c - the seed corpus of fuzz_socketcand: a python-can client's
 * session (tools/fuzz runs this with the corpus directory as its argument).
 */
#include <stdio.h>

int main(int argc, char **argv)
{
    static const char *const seeds[] = {
        "\x07< open vcan0 >< rawmode >< send 028 8 0 1 0 0 0 0 0 0 >< echo >",
        "\x03< open vcan0 >< send 1AAAAAAA 2 1 f1 >< bcmmode >< subscribe 0 0 123 >",
        "send 03D 3 64 0 1",
        "frame 07A 12.000000 01F122",
        "< open can0 >",
        "\x01< open vcan0 >< rawmode >< send 123 9 >< send zz 1 1 >< send 123 1 1 2 >",
    };
    if (argc != 2) {
        fprintf(stderr, "usage: gen_socketcand_seeds DIR\n");
        return 2;
    }
    for (unsigned i = 0; i < sizeof seeds / sizeof seeds[0]; i++) {
        char path[4096];
        snprintf(path, sizeof path, "%s/seed-%u", argv[1], i);
        FILE *f = fopen(path, "wb");
        if (f == NULL || fputs(seeds[i], f) == EOF || fclose(f) != 0) {
            perror(path);
            return 1;
        }
    }
    return 0;
}
