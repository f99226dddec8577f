/*
 * canecho - echo classic CAN frames on a raw AF_CAN socket.
 *
 *   canecho [-n COUNT] [-t SECONDS] IFACE
 *
 * Each frame received on IFACE goes back out with its identifier plus one
 * (so the sender can tell the echo from its own frame) and the same data.
 * Stops after COUNT frames (default: never) or SECONDS without a frame
 * (default 10). Prints "ready" on stdout once bound, so a caller can wait for it.
 * Used by the first system test to prove the real SocketCAN path.
 */
#include <errno.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

static void usage(void)
{
    fprintf(stderr, "usage: canecho [-n COUNT] [-t SECONDS] IFACE\n");
    exit(2);
}

int main(int argc, char **argv)
{
    long count = -1, idle_s = 10;
    int opt;
    while ((opt = getopt(argc, argv, "n:t:")) != -1) {
        char *end;
        switch (opt) {
        case 'n': count = strtol(optarg, &end, 10); if (*end || count < 1) usage(); break;
        case 't': idle_s = strtol(optarg, &end, 10); if (*end || idle_s < 1) usage(); break;
        default: usage();
        }
    }
    if (optind != argc - 1)
        usage();
    const char *ifname = argv[optind];

    int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s < 0) {
        perror("canecho: socket(PF_CAN)");
        return 1;
    }
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = (int)if_nametoindex(ifname);
    if (addr.can_ifindex == 0) {
        fprintf(stderr, "canecho: no such device %s: run `make vcan`\n", ifname);
        goto err;
    }
    if (bind(s, (struct sockaddr *)&addr, sizeof addr) < 0) {
        perror("canecho: bind");
        goto err;
    }
    printf("ready\n");
    fflush(stdout);

    for (long n = 0; count < 0 || n < count;) {
        struct pollfd p = { .fd = s, .events = POLLIN };
        int r = poll(&p, 1, (int)(idle_s * 1000));
        if (r < 0 && errno == EINTR)
            continue;
        if (r < 0) {
            perror("canecho: poll");
            goto err;
        }
        if (r == 0) {
            fprintf(stderr, "canecho: no frame for %ld s\n", idle_s);
            goto err;
        }
        struct can_frame f;
        ssize_t len = read(s, &f, sizeof f);
        if (len != (ssize_t)sizeof f) {
            perror("canecho: read");
            goto err;
        }
        f.can_id = (f.can_id & ~CAN_SFF_MASK) | ((f.can_id + 1) & CAN_SFF_MASK);
        if (write(s, &f, sizeof f) != (ssize_t)sizeof f) {
            perror("canecho: write");
            goto err;
        }
        n++;
    }
    close(s);
    return 0;
err:
    close(s);
    return 1;
}
