/*
 * main.c - the host (SIL) main of the reference firmware: the only file with OS calls.
 *
 *   pmsm_fw --link serial:/dev/pts/N [--idle-timeout S]
 *   pmsm_fw --link socket:fd:N [--idle-timeout S]     (a socket the bench passed down)
 *   pmsm_fw --link can:udp_multicast:GROUP[,base_id=0xNNN] [--idle-timeout S]
 *   pmsm_fw --replay FILE [--replay-out FILE]
 *
 * The firmware starts with its power-on defaults (ctl_default_config: the paper's AAVE
 * settings, Table 1 motor, ideal sensing) and takes every setting over the wire
 * (protocol v2 PARAM_SET, docs/protocol.md), as a board would: there are no controller
 * options on the command line.
 *
 * Serial mode opens the pty/tty (the `serial:` prefix is stripped), puts it in raw
 * mode (cfmakeraw) and blocks in select() until bytes arrive (it never spins). Replay
 * mode feeds the bytes of FILE (frames exactly as the bench writes them, PARAM_SETs
 * included) through the same protocol code and writes every frame it answers to
 * --replay-out (default: none), so the firmware can run under valgrind without a pty.
 *
 * Exit status: 0 after CONTROL STOP (or the end of a replay file), 2 bad arguments,
 * 3 the port cannot be opened/configured, 4 no frame for --idle-timeout seconds,
 * 5 the port was lost (EOF, EIO, write error). Messages go to stderr.
 *
 * On the TMS320F2812 this file is what gets replaced (docs/firmware.md): the control
 * ISR calls pfw_handle()/ctl_step(), SCI or eCAN replaces the pty, the CPU timer
 * replaces clock_gettime.
 */
#define _DEFAULT_SOURCE 1
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <fcntl.h>
#include <sched.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "controller.h"
#include "protocol.h"
#include "udp_can.h"

#define EXIT_STOP 0
#define EXIT_USAGE 2
#define EXIT_OPEN 3
#define EXIT_IDLE 4
#define EXIT_LOST 5

static const char *prog = "pmsm_fw";

typedef struct {
    int fd;                 /* serial: the port; -1 in replay mode */
    FILE *out;              /* replay: where answered frames go (may be NULL) */
    int lost;               /* a write failed */
    int write_errno;
    ucan_t *can;            /* CAN on udp_multicast: frames go there, not to fd */
    uint32_t base_id;       /* CAN identifier = base_id + message id */
} host_t;

static void usage(FILE *f)
{
    fprintf(f,
            "usage: %s --link serial:/dev/pts/N|socket:fd:N|can:udp_multicast:GROUP[,base_id=N] "
            "[--idle-timeout S] [--spin-us U]\n"
            "       %s --replay FILE [--replay-out FILE]\n"
            "Reference controller firmware (%s %d.%d, %s build, id %s), DUT side of protocol "
            "%d.\n"
            "It starts with the paper's AAVE settings (Table 1 motor, ideal sensing) and takes "
            "every setting over the wire (PARAM_SET, docs/protocol.md).\n"
            "  --idle-timeout S   exit (status 4) after S s without a byte (default 30; 0: "
            "never)\n"
            "  --spin-us U        poll the link U us for bytes before blocking (default 0)\n"
            "exit status: 0 CONTROL STOP, 2 bad arguments, 3 cannot open the port, "
            "4 idle, 5 port lost\n",
            prog, prog, PFW_FW_NAME, PFW_FW_MAJOR, PFW_FW_MINOR, PM_NUMERIC_NAME, PFW_BUILD_ID,
            PFW_PROTOCOL_VERSION);
}

static int bad_arg(const char *opt, const char *val, const char *why)
{
    if (val)
        fprintf(stderr, "%s: error: %s %s: %s (try --help)\n", prog, opt, val, why);
    else
        fprintf(stderr, "%s: error: %s: %s (try --help)\n", prog, opt, why);
    return EXIT_USAGE;
}

static int parse_double(const char *s, double *out)
{
    char *end;
    double v;
    if (!s || !*s)
        return -1;
    errno = 0;
    v = strtod(s, &end);
    if (*end != '\0' || errno == ERANGE || v != v)
        return -1;
    *out = v;
    return 0;
}

static uint32_t host_clock_ns(void *user)
{
    struct timespec ts;
    (void)user;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint32_t)((uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec);
}

static void host_send(void *user, unsigned id, const pm_byte payload[8])
{
    host_t *h = (host_t *)user;
    pm_byte wire[PFW_WIRE_BYTES];
    unsigned char bytes[PFW_WIRE_BYTES];
    int n, k;
    size_t done = 0;
    if (h->can) {
        unsigned char data[8];
        for (k = 0; k < 8; k++)
            data[k] = (unsigned char)(payload[k] & 0xFFu);
        if (!h->lost && ucan_send(h->can, h->base_id + id, data) != 0) {
            h->lost = 1;
            h->write_errno = errno;
        }
        return;
    }
    n = pfw_frame_encode(id, payload, wire);
    for (k = 0; k < n; k++)
        bytes[k] = (unsigned char)(wire[k] & 0xFFu);
    if (h->fd < 0) {
        if (h->out)
            fwrite(bytes, 1, (size_t)n, h->out);
        return;
    }
    while (done < (size_t)n && !h->lost) {
        ssize_t w = write(h->fd, bytes + done, (size_t)n - done);
        if (w < 0) {
            if (errno == EINTR || errno == EAGAIN)
                continue;
            h->lost = 1;
            h->write_errno = errno;
        } else {
            done += (size_t)w;
        }
    }
}

static void print_stats(const pfw_t *p, const char *why)
{
    const pfw_stats_t *s = &p->stats;
    fprintf(stderr,
            "%s: %s %d.%d (%s): %s; periods=%lu resent=%lu incomplete=%lu frames=%lu "
            "crc_errors=%lu framing_errors=%lu unknown_ids=%lu wrong_direction=%lu "
            "bad_commands=%lu version_mismatch=%lu overruns=%lu hellos=%lu resets=%lu "
            "param_sets=%lu commits=%lu nacks=%lu faults=%lu\n",
            prog, PFW_FW_NAME, PFW_FW_MAJOR, PFW_FW_MINOR, PM_NUMERIC_NAME, why,
            (unsigned long)s->computed, (unsigned long)s->resent_answers,
            (unsigned long)s->incomplete_samples, (unsigned long)s->frames,
            (unsigned long)s->crc_errors, (unsigned long)s->framing_errors,
            (unsigned long)s->unknown_ids, (unsigned long)s->wrong_direction,
            (unsigned long)s->bad_commands, (unsigned long)s->version_mismatch,
            (unsigned long)s->overruns, (unsigned long)s->hellos, (unsigned long)s->resets,
            (unsigned long)s->param_sets, (unsigned long)s->commits, (unsigned long)s->nacks,
            (unsigned long)s->fault_answers);
}

static int run_replay(pfw_t *p, host_t *h, const char *in_path, const char *out_path)
{
    FILE *in = fopen(in_path, "rb");
    unsigned char buf[4096];
    pm_byte bytes[4096];
    size_t n, k;
    int rc = EXIT_STOP;
    if (!in) {
        fprintf(stderr, "%s: error: cannot open replay file %s: %s\n", prog, in_path,
                strerror(errno));
        return EXIT_OPEN;
    }
    if (out_path) {
        h->out = fopen(out_path, "wb");
        if (!h->out) {
            fprintf(stderr, "%s: error: cannot create %s: %s\n", prog, out_path,
                    strerror(errno));
            fclose(in);
            return EXIT_OPEN;
        }
    }
    while ((n = fread(buf, 1, sizeof buf, in)) > 0) {
        for (k = 0; k < n; k++)
            bytes[k] = buf[k];
        if (pfw_feed(p, bytes, n) == PFW_STOPPED)
            break;
    }
    fclose(in);
    if (h->out && fclose(h->out) != 0) {
        fprintf(stderr, "%s: error: writing %s failed\n", prog, out_path);
        rc = EXIT_LOST;
    }
    print_stats(p, "replay done");
    return rc;
}

/* termios speed constant of a baud rate (0 if this host has none for it) */
static speed_t baud_constant(long baud)
{
    static const struct {
        long baud;
        speed_t code;
    } table[] = {
        {9600, B9600}, {19200, B19200}, {38400, B38400}, {57600, B57600},
        {115200, B115200}, {230400, B230400},
#ifdef B460800
        {460800, B460800}, {921600, B921600}, {1000000, B1000000}, {2000000, B2000000},
        {3000000, B3000000}, {4000000, B4000000},
#endif
    };
    size_t k;
    for (k = 0; k < sizeof table / sizeof table[0]; k++)
        if (table[k].baud == baud)
            return table[k].code;
    return 0;
}

static int serve_fd(pfw_t *p, host_t *h, int fd, const char *path, double idle_s);
static int run_can(pfw_t *p, host_t *h, const char *link, double idle_s);

static int run_serial(pfw_t *p, host_t *h, const char *link, double idle_s)
{
    char path[512];
    const char *at;
    struct termios tio;
    long baud = 0;
    size_t len;
    int fd;
    if (strncmp(link, "can:", 4) == 0)
        return run_can(p, h, link, idle_s);
    if (strncmp(link, "socket:fd:", 10) == 0) {
        /* a socket the bench passed down (--link socket): already open, not a tty */
        char *end;
        long n = strtol(link + 10, &end, 10);
        if (*end != '\0' || n < 0 || n > 65535) {
            fprintf(stderr, "%s: error: --link %s: socket:fd:N needs a descriptor number\n",
                    prog, link);
            return EXIT_USAGE;
        }
        fd = (int)n;
        if (fcntl(fd, F_GETFD) < 0) {
            fprintf(stderr, "%s: error: --link %s: descriptor %d is not open: %s\n", prog,
                    link, fd, strerror(errno));
            return EXIT_OPEN;
        }
        snprintf(path, sizeof path, "%s", link);
        return serve_fd(p, h, fd, path, idle_s);
    }
    if (strncmp(link, "serial:", 7) == 0)
        link += 7;
    at = strrchr(link, '@');                 /* serial:/dev/ttyUSB0@3000000 */
    if (at) {
        char *end;
        baud = strtol(at + 1, &end, 10);
        if (*end != '\0' || baud <= 0 || baud_constant(baud) == 0) {
            fprintf(stderr, "%s: error: --link: baud rate %s is not supported here\n", prog,
                    at + 1);
            return EXIT_USAGE;
        }
    }
    len = at ? (size_t)(at - link) : strlen(link);
    if (len == 0 || len >= sizeof path) {
        fprintf(stderr, "%s: error: --link: no port path or path too long\n", prog);
        return EXIT_USAGE;
    }
    memcpy(path, link, len);
    path[len] = '\0';
    fd = open(path, O_RDWR | O_NOCTTY);
    if (fd < 0) {
        fprintf(stderr, "%s: error: cannot open %s: %s\n", prog, path, strerror(errno));
        return EXIT_OPEN;
    }
    if (tcgetattr(fd, &tio) == 0) {
        cfmakeraw(&tio);
        tio.c_cc[VMIN] = 1;
        tio.c_cc[VTIME] = 0;
        tio.c_cflag |= CLOCAL | CREAD;
        if (baud) {
            cfsetispeed(&tio, baud_constant(baud));
            cfsetospeed(&tio, baud_constant(baud));
        }
        if (tcsetattr(fd, TCSANOW, &tio) != 0) {
            fprintf(stderr, "%s: error: cannot set %s to raw mode: %s\n", prog, path,
                    strerror(errno));
            close(fd);
            return EXIT_OPEN;
        }
    }   /* not a tty (a FIFO, a socket): use it as it is */
    return serve_fd(p, h, fd, path, idle_s);
}

/* answer frames on fd until CONTROL STOP, the idle time-out or the link's loss */
/* --spin-us: poll this long for bytes before blocking in select(). A VM wakes a
 * process blocked in select() 50-100 us late; a lockstep bench sets it (a real-time
 * bench does not: there only the bench spins, docs/performance.md). */
static double spin_us = 0.0;

static long long mono_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

/* bytes read within spin_us (> 0), end of file (0), or none yet (-1, errno EAGAIN).
 * Between two polls the CPU goes to any other runnable task on it (sched_yield): when
 * the bench shares this CPU, spinning through the time slice only delays the frame
 * this loop waits for; with the CPU otherwise idle sched_yield returns at once. */
static ssize_t spin_read(int fd, unsigned char *buf, size_t cap)
{
    long long end = mono_ns() + (long long)(spin_us * 1e3);
    ssize_t n;
    do {
        n = read(fd, buf, cap);
        if (n >= 0 || (errno != EAGAIN && errno != EINTR))
            return n;
        sched_yield();
    } while (mono_ns() < end);
    errno = EAGAIN;
    return -1;
}

static int serve_fd(pfw_t *p, host_t *h, int fd, const char *path, double idle_s)
{
    unsigned char buf[1024];
    pm_byte bytes[1024];
    h->fd = fd;
    if (spin_us > 0 && fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK) != 0) {
        fprintf(stderr, "%s: error: cannot make %s non-blocking for --spin-us: %s\n", prog,
                path, strerror(errno));
        return EXIT_OPEN;
    }
    for (;;) {
        fd_set rd;
        struct timeval tv, *tvp = NULL;
        ssize_t n = -1;
        int r;
        size_t k;
        if (spin_us > 0) {
            n = spin_read(fd, buf, sizeof buf);
            if (n < 0 && errno != EAGAIN) {
                fprintf(stderr, "%s: link lost: read on %s: %s\n", prog, path,
                        strerror(errno));
                print_stats(p, "link lost");
                close(fd);
                return EXIT_LOST;
            }
        }
        if (n >= 0)
            goto got;
        FD_ZERO(&rd);
        FD_SET(fd, &rd);
        if (idle_s > 0) {
            tv.tv_sec = (time_t)idle_s;
            tv.tv_usec = (suseconds_t)((idle_s - (double)tv.tv_sec) * 1e6);
            tvp = &tv;
        }
        r = select(fd + 1, &rd, NULL, NULL, tvp);
        if (r < 0) {
            if (errno == EINTR)
                continue;
            fprintf(stderr, "%s: link lost: select on %s: %s\n", prog, path, strerror(errno));
            print_stats(p, "link lost");
            close(fd);
            return EXIT_LOST;
        }
        if (r == 0) {
            fprintf(stderr, "%s: no frame for %g s on %s: bench gone, exiting\n", prog, idle_s,
                    path);
            print_stats(p, "idle timeout");
            close(fd);
            return EXIT_IDLE;
        }
        n = read(fd, buf, sizeof buf);
        if (n < 0 && (errno == EINTR || errno == EAGAIN))
            continue;
    got:
        if (n <= 0) {
            fprintf(stderr, "%s: link lost: read on %s: %s\n", prog, path,
                    n == 0 ? "end of file (the bench closed the port)" : strerror(errno));
            print_stats(p, "link lost");
            close(fd);
            return EXIT_LOST;
        }
        for (k = 0; k < (size_t)n; k++)
            bytes[k] = buf[k];
        r = pfw_feed(p, bytes, (size_t)n);
        if (h->lost) {
            fprintf(stderr, "%s: link lost: write on %s: %s\n", prog, path,
                    strerror(h->write_errno));
            print_stats(p, "link lost");
            close(fd);
            return EXIT_LOST;
        }
        if (r == PFW_STOPPED) {
            print_stats(p, "CONTROL STOP");
            close(fd);
            return EXIT_STOP;
        }
    }
}

/* can:udp_multicast:GROUP[,base_id=N]: python-can's udp_multicast interface */
static int run_can(pfw_t *p, host_t *h, const char *link, double idle_s)
{
    static ucan_t can;
    char group[64], err[256];
    const char *rest = link + 4, *comma;
    size_t len;
    unsigned long base = 0x100;
    if (strncmp(rest, "udp_multicast:", 14) != 0) {
        fprintf(stderr, "%s: error: --link %s: the host build speaks CAN on udp_multicast "
                "only (can:udp_multicast:GROUP), else serial:/dev/pts/N or socket:fd:N\n",
                prog, link);
        return EXIT_USAGE;
    }
    rest += 14;
    comma = strchr(rest, ',');
    len = comma ? (size_t)(comma - rest) : strlen(rest);
    if (comma) {
        char *end;
        if (strncmp(comma, ",base_id=", 9) != 0) {
            fprintf(stderr, "%s: error: --link %s: after the group only ,base_id=N\n", prog,
                    link);
            return EXIT_USAGE;
        }
        base = strtoul(comma + 9, &end, 0);
        if (*end != '\0' || comma[9] == '\0' || base > 0x780) {
            fprintf(stderr, "%s: error: --link %s: base_id must be 0 ... 0x780\n", prog, link);
            return EXIT_USAGE;
        }
    }
    if (len == 0 || len >= sizeof group) {
        fprintf(stderr, "%s: error: --link %s: no multicast group\n", prog, link);
        return EXIT_USAGE;
    }
    memcpy(group, rest, len);
    group[len] = '\0';
    if (ucan_open(&can, group, err, sizeof err) != 0) {
        fprintf(stderr, "%s: error: --link %s: %s\n", prog, link, err);
        return EXIT_OPEN;
    }
    h->can = &can;
    h->base_id = (uint32_t)base;
    for (;;) {
        fd_set rd;
        struct timeval tv, *tvp = NULL;
        unsigned char buf[1024];
        pm_byte payload[8];
        ucan_frame_t f;
        ssize_t n;
        int r, k;
        FD_ZERO(&rd);
        FD_SET(can.fd, &rd);
        if (idle_s > 0) {
            tv.tv_sec = (time_t)idle_s;
            tv.tv_usec = (suseconds_t)((idle_s - (double)tv.tv_sec) * 1e6);
            tvp = &tv;
        }
        r = select(can.fd + 1, &rd, NULL, NULL, tvp);
        if (r < 0 && errno == EINTR)
            continue;
        if (r < 0) {
            fprintf(stderr, "%s: link lost: select on %s: %s\n", prog, link, strerror(errno));
            print_stats(p, "link lost");
            return EXIT_LOST;
        }
        if (r == 0) {
            fprintf(stderr, "%s: no frame for %g s on %s: bench gone, exiting\n", prog, idle_s,
                    link);
            print_stats(p, "idle timeout");
            return EXIT_IDLE;
        }
        n = recv(can.fd, buf, sizeof buf, 0);
        if (n < 0) {
            if (errno == EINTR || errno == EAGAIN)
                continue;
            fprintf(stderr, "%s: link lost: recv on %s: %s\n", prog, link, strerror(errno));
            print_stats(p, "link lost");
            return EXIT_LOST;
        }
        if (ucan_parse(buf, (size_t)n, &f) != 0) {
            p->stats.framing_errors++;          /* not a python-can frame */
            continue;
        }
        if (ucan_is_own_echo(&can, &f))
            continue;
        if (f.extended || f.arbitration_id < h->base_id
            || f.arbitration_id - h->base_id > 0xFFu) {
            p->stats.unknown_ids++;
            continue;
        }
        if (f.remote || f.error || f.dlc != 8 || f.data_len != 8) {
            p->stats.framing_errors++;          /* (a truncated frame) */
            continue;
        }
        p->stats.frames++;
        for (k = 0; k < 8; k++)
            payload[k] = (pm_byte)f.data[k];
        r = pfw_handle(p, f.arbitration_id - h->base_id, payload);
        if (h->lost) {
            fprintf(stderr, "%s: link lost: send on %s: %s\n", prog, link,
                    strerror(h->write_errno));
            print_stats(p, "link lost");
            return EXIT_LOST;
        }
        if (r == PFW_STOPPED) {
            print_stats(p, "CONTROL STOP");
            return EXIT_STOP;
        }
    }
}

int main(int argc, char **argv)
{
    static ctl_t ctl;
    static pfw_t proto;
    ctl_config_t cfg;
    host_t host = {-1, NULL, 0, 0, NULL, 0x100};
    const char *link = NULL, *replay = NULL, *replay_out = NULL, *why = NULL;
    double idle_s = 30.0;
    int i;

    ctl_default_config(&cfg);
    for (i = 1; i < argc; i++) {
        const char *opt = argv[i], *val;
        if (strcmp(opt, "--help") == 0 || strcmp(opt, "-h") == 0) {
            usage(stdout);
            return 0;
        }
        if (strcmp(opt, "--version") == 0) {
            printf("%s %d.%d (%s build, id %s, protocol %d)\n", PFW_FW_NAME, PFW_FW_MAJOR,
                   PFW_FW_MINOR, PM_NUMERIC_NAME, PFW_BUILD_ID, PFW_PROTOCOL_VERSION);
            return 0;
        }
        if (strncmp(opt, "--", 2) != 0)
            return bad_arg(opt, NULL, "unexpected argument");
        if (i + 1 >= argc)
            return bad_arg(opt, NULL, "needs a value");
        val = argv[++i];
        if (strcmp(opt, "--idle-timeout") == 0) {
            if (parse_double(val, &idle_s) != 0 || idle_s < 0 || idle_s > 1e6)
                return bad_arg(opt, val, "must be seconds >= 0 (0: never)");
            continue;
        }
        if (strcmp(opt, "--link") == 0) {
            link = val;
            continue;
        }
        if (strcmp(opt, "--spin-us") == 0) {
            if (parse_double(val, &spin_us) != 0 || spin_us < 0 || spin_us > 1e6)
                return bad_arg(opt, val, "must be microseconds 0 ... 1000000");
            continue;
        }
        if (strcmp(opt, "--replay") == 0) {
            replay = val;
            continue;
        }
        if (strcmp(opt, "--replay-out") == 0) {
            replay_out = val;
            continue;
        }
        return bad_arg(opt, NULL, "unknown option (settings are taken over the wire: "
                       "PARAM_SET, docs/protocol.md)");
    }
    if (!link && !replay)
        return bad_arg("--link", NULL, "is required (serial:/dev/pts/N), or --replay FILE");
    if (link && replay)
        return bad_arg("--replay", replay, "cannot be combined with --link");
    if (ctl_configure(&ctl, &cfg, &why) != 0) {
        fprintf(stderr, "%s: error: %s\n", prog, why);
        return EXIT_USAGE;
    }
    pfw_init(&proto, &ctl, host_send, host_clock_ns, &host);
    if (replay)
        return run_replay(&proto, &host, replay, replay_out);
    return run_serial(&proto, &host, link, idle_s);
}
