/*
 * gen_mcap_seeds.c - the seed corpus of fuzz_mcap: small ddrive recordings written by
 * sim/mcap.c, unchunked and in zstd chunks (tools/fuzz runs this with the corpus
 * directory as its argument).
 */
#include "../../sim/mcap.c"

static const char *const frames[] = {
    "{\"id\":34,\"data\":\"010078\",\"direction\":\"rx\"}",
    "{\"id\":33,\"data\":\"020002000000\",\"direction\":\"tx\"}",
    "{\"direction\": \"rx\", \"data\": \"\", \"id\": 32}",
    "{\"id\":536870911,\"data\":\"00\",\"direction\":\"rx\"}",
    "{\"id\":36,\"data\":\"2c01f4010050\",\"direction\":\"rx\"}",
};

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: gen_mcap_seeds DIR\n");
        return 2;
    }
    for (unsigned zstd = 0; zstd < 2; zstd++) {
        char path[4096];
        snprintf(path, sizeof path, "%s/seed-%u", argv[1], zstd);
        FILE *f = fopen(path, "wb");
        if (f == NULL) {
            perror(path);
            return 1;
        }
        mcap_writer_t w;
        mcap_open(&w, f, "", "gen_mcap_seeds", zstd != 0);
        uint16_t s = mcap_schema(&w, "ddrive.CanFrame", "jsonschema", "{}", 2);
        uint16_t other = mcap_channel(&w, 0, "/other", "json");
        uint16_t raw = mcap_channel(&w, s, "/ddrive/can", "json");
        for (unsigned i = 0; i < sizeof frames / sizeof frames[0]; i++) {
            mcap_message(&w, other, i * 1000u, "{}", 2);
            mcap_message(&w, raw, i * 2000u, frames[i], strlen(frames[i]));
        }
        if (!mcap_close(&w) || fclose(f) != 0) {
            perror(path);
            return 1;
        }
    }
    return 0;
}
