/*
 * opts.h - ddrive-sim's command line (docs/simulator.md §2), parsed with getopt_long.
 */
#ifndef DDRIVE_SIM_OPTS_H
#define DDRIVE_SIM_OPTS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#define SIM_OPTS_MAX_FAULTS 16
#define SIM_REPLAY_TAIL_US 1000000u /* --replay without --duration ends 1 s after its last frame */

typedef struct {
    const char *channel;         /* --channel, default "vcan0" */
    bool channel_given;          /* --channel was on the command line */
    int node;                    /* --node 1..62, default 1 */
    bool node_given;             /* --node was on the command line */
    const char *robot_path;      /* --robot FILE; NULL = built-in default robot */
    const char *nvm_path;        /* --nvm FILE; NULL = parameter store in memory */
    double speed;                /* --speed >= 0 (0 = as fast as possible), default 1 */
    double duration_s;           /* --duration > 0 s of simulated time; 0 = until signalled
                                    (with --replay: until SIM_REPLAY_TAIL_US after its last frame) */
    bool truth;                  /* --truth: send SIM_TRUTH */
    const char *log_path;        /* --log FILE.csv; NULL = none */
    const char *replay_path;     /* --replay FILE.log; NULL = none */
    const char *faults[SIM_OPTS_MAX_FAULTS]; /* --fault KIND@T[+DURATION][:ARG], raw, in order */
    int fault_count;
    uint32_t epoch_us;           /* --epoch-us: the firmware's 32-bit us time base at
                                    simulated time 0 (the plant starts at 0), default 0 */
    const char *tx_log_path;     /* --tx-log FILE: every frame sent, candump -L format,
                                    simulated timestamps; NULL = none */
    const char *estop_log_path;  /* --estop-log FILE: every ESTOP that reached the
                                    firmware, candump -L format, simulated timestamps */
    bool lockstep;               /* --lockstep: run only the steps SIM_STEP grants */
    bool socketcand;             /* --socketcand or --socketcand-join: the bus over TCP */
    bool socketcand_join;        /* --socketcand-join HOST:PORT: a client of that server */
    bool socketcand_remote;      /* --socketcand-remote: a non-loopback address is meant */
    char socketcand_addr[64];    /* the address served (default 127.0.0.1) or joined */
    uint16_t socketcand_port;    /* the port (0 = a free one, served only) */
    const char *open_loop_in;    /* --open-loop VOLTAGES.csv; NULL = closed loop */
    const char *open_loop_out;   /* --out STATE.csv (open loop only) */
    double sample_period_s;      /* --sample-period > 0 s, default 0.001 (open loop only) */
    uint64_t seed;               /* --seed N: overrides the robot file's [imperfections] seed */
    bool seed_given;             /* --seed was on the command line */
    bool print_factory;          /* --print-factory: the robot's factory configuration, JSON */
    const char *pil_path;        /* --pil ELF: the firmware image in QEMU (docs/pil.md); NULL = built in */
    const char *pil_machine;     /* --pil-machine NAME: QEMU machine; NULL = from the ELF */
    const char *pil_stats_path;  /* --pil-stats FILE.csv: instructions of each step (--pil) */
    const char *pil_trigger;     /* --pil-trigger KIND@US: a test-only guest fault (--pil) */
    bool help;                   /* --help */
} sim_opts_t;

/* Parse argv into *o (defaults first). Strings point into argv. Returns true on
 * success; on a bad argument returns false with a message naming the option in
 * err (e.g. "--node: must be an integer in 1..62, got '70'"). Checks: numbers
 * and ranges, --fault shape (KIND@T[+DURATION][:ARG], T >= 0, DURATION > 0, at
 * most 16), --epoch-us an integer 0..2^32-1 (decimal or 0x hex), --open-loop
 * needs --out (and the reverse), closed-loop options are refused with
 * --open-loop and --sample-period without it, no positional arguments. */
__attribute__((warn_unused_result))
bool sim_opts_parse(sim_opts_t *o, int argc, char **argv, char *err, size_t err_len);

/* Print the usage (docs/simulator.md §2) to f. */
void sim_opts_usage(FILE *f);

#endif /* DDRIVE_SIM_OPTS_H */
