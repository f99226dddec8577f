/*
 * fuzz_mcap.c - libFuzzer target: `ddrive-sim --replay FILE.mcap` on any bytes
 * (sim/mcap.c's reader, zstd chunks included, and sim/replay.c's raw-frame parser).
 *
 * The input is the file: its /ddrive/can rx frames are loaded as --replay loads them.
 * What must hold: nothing crashes, reads out of bounds or leaks (ASan, UBSan); a load
 * that fails says why in one line; one that succeeds gives classic frames of at most 8
 * bytes at non-decreasing times. Both files are built into this one to reach their
 * static functions.
 */
#include "../../sim/mcap.c"
#include "../../sim/replay.c"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    replay_t r;
    memset(&r, 0, sizeof r);
    mcap_ctx_t c = { .r = &r };
    bool found = false;
    char err[256] = "";
    if (!mcap_read_mem(data, size, "/ddrive/can", on_raw, &c, &found, err, sizeof err)) {
        if (err[0] == '\0' || strchr(err, '\n') != NULL)
            __builtin_trap(); /* every failure says why, in one line */
    } else {
        for (size_t i = 0; i < r.count; i++) {
            if (r.frames[i].frame.dlc > 8 || r.frames[i].frame.id > 0x7FF)
                __builtin_trap();
            if (i > 0 && r.frames[i].t_us < r.frames[i - 1].t_us)
                __builtin_trap();
        }
    }
    replay_free(&r);
    return 0;
}
