/* A controller in its own process, in lockstep with heli-mj over TCP, in C.
 *
 *   gcc -O2 -ffp-contract=off -I../fmu -o pid_server pid_server.c
 *   ./pid_server [PORT]          # prints "listening on PORT"
 *   heli-mj run --controller tcp://127.0.0.1:PORT
 *
 * The law of ../fmu/pid_law.h; the wire format of heli_mj/loop/lockstep.py
 * (docs/controllers.md): heli-mj sends 14 little-endian float64 [kind, t, y[6], r[6]],
 * the controller replies 3 [kind, u_front, u_back]; kind 1 HELLO (t = Ts, reply
 * [1, 1, 0]), 2 STEP, 3 BYE (no reply). One process per connection (fork), so a study's
 * parallel runs each get their own controller state. Assumes a little-endian host. */
#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>
#include "pid_law.h"

static int read_exactly(int fd, void *buf, size_t n) {
    size_t got = 0;
    while (got < n) {
        ssize_t k = read(fd, (char *)buf + got, n - got);
        if (k <= 0) return -1;
        got += (size_t)k;
    }
    return 0;
}

static int write_all(int fd, const void *buf, size_t n) {
    size_t put = 0;
    while (put < n) {
        ssize_t k = write(fd, (const char *)buf + put, n - put);
        if (k <= 0) return -1;
        put += (size_t)k;
    }
    return 0;
}

static void serve(int fd) {
    pid_law law;
    double req[14], rep[3], Ts = 0.0;
    pid_law_defaults(&law);
    for (;;) {
        if (read_exactly(fd, req, sizeof req) != 0) return;
        if (req[0] == 3.0) return;                          /* BYE */
        if (req[0] == 1.0) {                                /* HELLO: t is Ts */
            Ts = req[1];
            law.z = 0.0;
            rep[0] = 1.0; rep[1] = 1.0; rep[2] = 0.0;
        } else {                                            /* STEP */
            rep[0] = 2.0;
            pid_law_step(&law, Ts, &req[2], &req[8], &rep[1]);
        }
        if (write_all(fd, rep, sizeof rep) != 0) return;
    }
}

int main(int argc, char **argv) {
    int port = argc > 1 ? atoi(argv[1]) : 0, one = 1;
    struct sockaddr_in addr = {0};
    socklen_t len = sizeof addr;
    int lfd = socket(AF_INET, SOCK_STREAM, 0);
    signal(SIGCHLD, SIG_IGN);                               /* no zombies */
    setsockopt(lfd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    addr.sin_port = htons((unsigned short)port);
    if (bind(lfd, (struct sockaddr *)&addr, sizeof addr) != 0 || listen(lfd, 16) != 0) {
        perror("pid_server");
        return 1;
    }
    getsockname(lfd, (struct sockaddr *)&addr, &len);
    printf("listening on %d\n", ntohs(addr.sin_port));
    fflush(stdout);
    for (;;) {
        int fd = accept(lfd, NULL, NULL);
        if (fd < 0) continue;
        setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
        if (fork() == 0) {
            close(lfd);
            serve(fd);
            close(fd);
            _exit(0);
        }
        close(fd);
    }
}
