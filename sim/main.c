/*
 * main.c - ddrive-sim: parse the command line, load the robot, run the open
 * loop or the closed loop. The process's only singletons live here.
 */
#include <signal.h>
#include <stdio.h>
#include <string.h>

#include "closedloop.h"
#include "openloop.h"
#include "opts.h"
#include "robot.h"
#include "factory.h"

static volatile sig_atomic_t stop_requested; /* set by SIGINT / SIGTERM */
static sim_opts_t opts;
static robot_t robot;
static params_t factory; /* the robot file's factory configuration (sim/factory.h) */

static void on_signal(int sig)
{
    (void)sig;
    stop_requested = 1;
}

int main(int argc, char **argv)
{
    char err[512];
    if (!sim_opts_parse(&opts, argc, argv, err, sizeof err)) {
        fprintf(stderr, "ddrive-sim: %s\n(try 'ddrive-sim --help')\n", err);
        return 2;
    }
    if (opts.help) {
        sim_opts_usage(stdout);
        return 0;
    }
    robot_defaults(&robot);
    if (opts.robot_path != NULL && !robot_load(&robot, opts.robot_path, err, sizeof err)) {
        fprintf(stderr, "ddrive-sim: %s\n", err);
        return 2;
    }
    if (opts.seed_given)
        robot.imp.seed = opts.seed; /* docs/imperfections.md §8 */
    if (opts.print_factory) {
        if (!factory_params(&robot, opts.robot_path ? opts.robot_path : "robots/default.ini (built in)",
                            &factory, err, sizeof err)) {
            fprintf(stderr, "ddrive-sim: %s\n", err);
            return 2;
        }
        factory_print_json(stdout, &robot, &factory);
        return 0;
    }
    if (opts.open_loop_in != NULL)
        return openloop_run(&opts, &robot);

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    if (opts.robot_path != NULL && !factory_params(&robot, opts.robot_path, &factory, err, sizeof err)) {
        fprintf(stderr, "ddrive-sim: %s\n", err);
        return 2;
    }
    return closedloop_run(&opts, &robot, opts.robot_path != NULL ? &factory : NULL, &stop_requested);
}
