/*
 * udp_can.c - see udp_can.h. The datagram is python-can's pack_message: a MessagePack map
 * of 11 keys in a fixed order (timestamp, arbitration_id, is_extended_id, is_remote_frame,
 * is_error_frame, channel, dlc, data, is_fd, bitrate_switch, error_state_indicator); a
 * receiver reads it by key and ignores timestamp and channel (docs/protocol.md §5).
 */
#define _DEFAULT_SOURCE 1
#define _POSIX_C_SOURCE 200809L

#include "udp_can.h"

#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#ifndef IP_MULTICAST_ALL
#define IP_MULTICAST_ALL 49       /* Linux: deliver only the groups this socket joined */
#endif

int ucan_open(ucan_t *u, const char *group, char *err, size_t err_len)
{
    struct sockaddr_in addr;
    struct ip_mreq mreq;
    struct in_addr g;
    int one = 1, zero = 0, ttl = 1;
    memset(u, 0, sizeof *u);
    u->fd = -1;
    if (inet_pton(AF_INET, group, &g) != 1 || (ntohl(g.s_addr) >> 28) != 0xE) {
        snprintf(err, err_len, "%s is not an IPv4 multicast group (224.0.0.0/4)", group);
        return -1;
    }
    u->group = g.s_addr;
    u->fd = socket(AF_INET, SOCK_DGRAM, 0);
    if (u->fd < 0) {
        snprintf(err, err_len, "socket: %s", strerror(errno));
        return -1;
    }
    /* every party on this host binds the same port (python-can does the same) */
    setsockopt(u->fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
#ifdef SO_REUSEPORT
    setsockopt(u->fd, SOL_SOCKET, SO_REUSEPORT, &one, sizeof one);
#endif
    memset(&addr, 0, sizeof addr);
    addr.sin_family = AF_INET;
    addr.sin_port = htons(UCAN_PORT);
    addr.sin_addr.s_addr = htonl(INADDR_ANY);
    if (bind(u->fd, (struct sockaddr *)&addr, sizeof addr) != 0) {
        snprintf(err, err_len, "bind to port %d: %s", UCAN_PORT, strerror(errno));
        close(u->fd);
        return -1;
    }
    mreq.imr_multiaddr = g;
    mreq.imr_interface.s_addr = htonl(INADDR_ANY);
    if (setsockopt(u->fd, IPPROTO_IP, IP_ADD_MEMBERSHIP, &mreq, sizeof mreq) != 0) {
        snprintf(err, err_len, "joining %s: %s (is there a multicast route, e.g. "
                 "`ip route add 239.0.0.0/8 dev lo`?)", group, strerror(errno));
        close(u->fd);
        return -1;
    }
    /* without this Linux delivers every group any socket on the host joined: another
       session's samples (docs/protocol.md, "Session isolation on CAN") */
    setsockopt(u->fd, IPPROTO_IP, IP_MULTICAST_ALL, &zero, sizeof zero);
    setsockopt(u->fd, IPPROTO_IP, IP_MULTICAST_TTL, &ttl, sizeof ttl);
    return 0;
}

/* --- MessagePack, the few types python-can's map holds --------------------------- */

static size_t put_str(unsigned char *o, const char *s)
{
    size_t n = strlen(s);             /* every key is < 32 bytes: a fixstr */
    o[0] = (unsigned char)(0xA0u | n);
    memcpy(o + 1, s, n);
    return n + 1;
}

static size_t put_uint(unsigned char *o, uint32_t v)
{
    if (v < 0x80u) {
        o[0] = (unsigned char)v;
        return 1;
    }
    if (v < 0x100u) {
        o[0] = 0xCC;
        o[1] = (unsigned char)v;
        return 2;
    }
    if (v < 0x10000u) {
        o[0] = 0xCD;
        o[1] = (unsigned char)(v >> 8);
        o[2] = (unsigned char)v;
        return 3;
    }
    o[0] = 0xCE;
    o[1] = (unsigned char)(v >> 24);
    o[2] = (unsigned char)(v >> 16);
    o[3] = (unsigned char)(v >> 8);
    o[4] = (unsigned char)v;
    return 5;
}

int ucan_send(ucan_t *u, uint32_t arbitration_id, const unsigned char data[8])
{
    unsigned char o[256];
    size_t n = 0;
    struct sockaddr_in to;
    struct timespec ts;
    union {
        double d;
        uint64_t u;
    } t;
    int k, slot;
    clock_gettime(CLOCK_REALTIME, &ts);
    t.d = (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
    o[n++] = 0x8B;                    /* a map of 11 */
    n += put_str(o + n, "timestamp");
    o[n++] = 0xCB;                    /* float 64, big-endian */
    for (k = 7; k >= 0; k--)
        o[n++] = (unsigned char)(t.u >> (8 * k));
    n += put_str(o + n, "arbitration_id");
    n += put_uint(o + n, arbitration_id);
    n += put_str(o + n, "is_extended_id");
    o[n++] = 0xC2;
    n += put_str(o + n, "is_remote_frame");
    o[n++] = 0xC2;
    n += put_str(o + n, "is_error_frame");
    o[n++] = 0xC2;
    n += put_str(o + n, "channel");
    o[n++] = 0xC0;
    n += put_str(o + n, "dlc");
    o[n++] = 8;
    n += put_str(o + n, "data");
    o[n++] = 0xC4;
    o[n++] = 8;
    memcpy(o + n, data, 8);
    n += 8;
    n += put_str(o + n, "is_fd");
    o[n++] = 0xC2;
    n += put_str(o + n, "bitrate_switch");
    o[n++] = 0xC2;
    n += put_str(o + n, "error_state_indicator");
    o[n++] = 0xC2;
    for (slot = 0; slot < UCAN_ECHOES && u->echo_used[slot]; slot++)
        ;
    if (slot == UCAN_ECHOES)          /* too many unheard: forget the oldest guess */
        slot = 0;
    u->echo_used[slot] = 1;
    u->echo_id[slot] = arbitration_id;
    memcpy(u->echo_data[slot], data, 8);
    memset(&to, 0, sizeof to);
    to.sin_family = AF_INET;
    to.sin_port = htons(UCAN_PORT);
    to.sin_addr.s_addr = u->group;
    for (;;) {
        ssize_t w = sendto(u->fd, o, n, 0, (struct sockaddr *)&to, sizeof to);
        if (w == (ssize_t)n)
            return 0;
        if (w < 0 && errno == EINTR)
            continue;
        return -1;
    }
}

typedef struct {
    const unsigned char *p, *end;
} rd_t;

static int rd_u(rd_t *r, size_t n, uint64_t *v)
{
    size_t k;
    if ((size_t)(r->end - r->p) < n)
        return -1;
    *v = 0;
    for (k = 0; k < n; k++)
        *v = (*v << 8) | r->p[k];
    r->p += n;
    return 0;
}

/* one value: kind 'i' (integer in *iv), 'b' (bool in *iv), 's' (string/bytes at *ptr,
   *len), 'n' (nil), 'f' (float, skipped); -1 for a type this reader does not take */
static int rd_value(rd_t *r, int *kind, int64_t *iv, const unsigned char **ptr, size_t *len)
{
    uint64_t v;
    unsigned t;
    if (r->p >= r->end)
        return -1;
    t = *r->p++;
    *kind = 'i';
    if (t < 0x80u) {
        *iv = t;
        return 0;
    }
    if (t >= 0xE0u) {
        *iv = (int64_t)t - 256;
        return 0;
    }
    if ((t & 0xE0u) == 0xA0u || t == 0xD9 || t == 0xDA || t == 0xC4 || t == 0xC5) {
        size_t n = t & 0x1Fu;
        if (t == 0xD9 || t == 0xC4 || t == 0xDA || t == 0xC5) {
            if (rd_u(r, (t == 0xDA || t == 0xC5) ? 2 : 1, &v) != 0)
                return -1;
            n = (size_t)v;
        }
        if ((size_t)(r->end - r->p) < n)
            return -1;
        *kind = 's';
        *ptr = r->p;
        *len = n;
        r->p += n;
        return 0;
    }
    switch (t) {
    case 0xC0:
        *kind = 'n';
        return 0;
    case 0xC2:
    case 0xC3:
        *kind = 'b';
        *iv = t == 0xC3;
        return 0;
    case 0xCA:
    case 0xCB:
        *kind = 'f';
        return rd_u(r, t == 0xCA ? 4 : 8, &v);
    case 0xCC: case 0xCD: case 0xCE: case 0xCF:
        if (rd_u(r, (size_t)1 << (t - 0xCC), &v) != 0)
            return -1;
        *iv = (int64_t)v;
        return 0;
    case 0xD0: case 0xD1: case 0xD2: case 0xD3: {
        size_t n = (size_t)1 << (t - 0xD0);
        if (rd_u(r, n, &v) != 0)
            return -1;
        if (n < 8 && (v >> (8 * n - 1)) & 1u)       /* sign-extend */
            v |= ~(uint64_t)0 << (8 * n);
        *iv = (int64_t)v;
        return 0;
    }
    default:
        return -1;
    }
}

static int key_is(const unsigned char *k, size_t n, const char *name)
{
    return strlen(name) == n && memcmp(k, name, n) == 0;
}

int ucan_parse(const unsigned char *d, size_t n, ucan_frame_t *f)
{
    rd_t r;
    uint64_t entries;
    int have_id = 0, have_data = 0;
    size_t e;
    r.p = d;
    r.end = d + n;
    memset(f, 0, sizeof *f);
    if (n == 0)
        return -1;
    if ((d[0] & 0xF0u) == 0x80u) {
        entries = d[0] & 0x0Fu;
        r.p++;
    } else if (d[0] == 0xDE) {
        r.p++;
        if (rd_u(&r, 2, &entries) != 0)
            return -1;
    } else {
        return -1;
    }
    for (e = 0; e < entries; e++) {
        int kind;
        int64_t iv = 0;
        const unsigned char *key, *val = 0;
        size_t klen, vlen = 0;
        if (rd_value(&r, &kind, &iv, &key, &klen) != 0 || kind != 's')
            return -1;
        if (rd_value(&r, &kind, &iv, &val, &vlen) != 0)
            return -1;
        if (key_is(key, klen, "arbitration_id") && kind == 'i') {
            f->arbitration_id = (uint32_t)iv;
            have_id = 1;
        } else if (key_is(key, klen, "is_extended_id")) {
            f->extended = kind == 'b' && iv;
        } else if (key_is(key, klen, "is_remote_frame")) {
            f->remote = kind == 'b' && iv;
        } else if (key_is(key, klen, "is_error_frame")) {
            f->error = kind == 'b' && iv;
        } else if (key_is(key, klen, "dlc") && kind == 'i') {
            f->dlc = (unsigned)iv;
        } else if (key_is(key, klen, "data") && kind == 's') {
            f->data_len = vlen > sizeof f->data ? sizeof f->data : vlen;
            memcpy(f->data, val, f->data_len);
            have_data = 1;
        }
    }
    return have_id && have_data ? 0 : -1;
}

int ucan_is_own_echo(ucan_t *u, const ucan_frame_t *f)
{
    int k;
    if (f->extended || f->data_len != 8)
        return 0;
    for (k = 0; k < UCAN_ECHOES; k++)
        if (u->echo_used[k] && u->echo_id[k] == f->arbitration_id
            && memcmp(u->echo_data[k], f->data, 8) == 0) {
            u->echo_used[k] = 0;
            u->echoes++;
            return 1;
        }
    return 0;
}
