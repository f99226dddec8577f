/*
 * paced_echo.c - docs/targets.md figure 4 baseline: a responder paced like ddrive-sim
 * at --speed 1, without the simulator.
 *
 *   paced_echo IFACE SECONDS
 *
 * Every 1 ms (absolute deadlines on CLOCK_MONOTONIC, as sim/closedloop.c paces
 * its steps) it reads every frame waiting on a non-blocking raw CAN socket and
 * answers each frame with identifier 0x028 (node 1's PARAM_REQUEST) by the same
 * data on 0x029 (PARAM_RESPONSE), then sleeps until the next deadline. So the
 * round trip a client sees through it is this machine's floor for a 1 kHz
 * timer-paced responder: half a period on average plus the timer's wake-up
 * latency. Prints "ready" once bound; exits after SECONDS.
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: paced_echo IFACE SECONDS\n");
        return 2;
    }
    int fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (fd < 0) {
        perror("socket");
        return 1;
    }
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = (int)if_nametoindex(argv[1]);
    if (addr.can_ifindex == 0 || bind(fd, (struct sockaddr *)&addr, sizeof addr) < 0) {
        perror(argv[1]);
        return 1;
    }
    struct can_filter flt = { .can_id = 0x028, .can_mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG };
    setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, &flt, sizeof flt);
    fcntl(fd, F_SETFL, fcntl(fd, F_GETFL, 0) | O_NONBLOCK);
    printf("ready\n");
    fflush(stdout);

    long steps = atol(argv[2]) * 1000L;
    struct timespec next;
    clock_gettime(CLOCK_MONOTONIC, &next);
    for (long k = 0; k < steps; k++) {
        struct can_frame f;
        while (read(fd, &f, sizeof f) == (ssize_t)sizeof f) {
            f.can_id = 0x029;
            if (write(fd, &f, sizeof f) != (ssize_t)sizeof f)
                perror("write");
        }
        next.tv_nsec += 1000000L;
        if (next.tv_nsec >= 1000000000L) {
            next.tv_nsec -= 1000000000L;
            next.tv_sec++;
        }
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL) == EINTR) {
        }
    }
    close(fd);
    return 0;
}
