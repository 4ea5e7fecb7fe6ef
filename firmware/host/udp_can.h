/*
 * udp_can.h - classic CAN frames on python-can's udp_multicast interface, for the host
 * build (docs/protocol.md section 5, "Joining the udp_multicast CAN link from another
 * program"): one MessagePack map per frame, UDP port 43113, one IPv4 multicast group per
 * bench session. POSIX sockets; on a board the eCAN mailboxes take this file's place.
 */
#ifndef PMSM_UDP_CAN_H
#define PMSM_UDP_CAN_H

#include <stddef.h>
#include <stdint.h>

#define UCAN_PORT 43113
#define UCAN_ECHOES 32            /* own frames sent and not yet heard back */

typedef struct {
    uint32_t arbitration_id;
    int extended, remote, error;
    unsigned dlc;
    unsigned char data[64];
    size_t data_len;
} ucan_frame_t;

typedef struct {
    int fd;
    uint32_t group;               /* network byte order */
    /* the frames we sent: udp_multicast loops them back to us */
    uint32_t echo_id[UCAN_ECHOES];
    unsigned char echo_data[UCAN_ECHOES][8];
    int echo_used[UCAN_ECHOES];
    unsigned long echoes;
} ucan_t;

/* join GROUP (dotted IPv4) on port 43113; 0, or -1 with a message in err */
int ucan_open(ucan_t *u, const char *group, char *err, size_t err_len);
/* one 8-byte classic frame as python-can's pack_message would write it; 0 or -1 */
int ucan_send(ucan_t *u, uint32_t arbitration_id, const unsigned char data[8]);
/* one datagram -> frame: 0, or -1 if it is not a python-can frame map */
int ucan_parse(const unsigned char *d, size_t n, ucan_frame_t *f);
/* 1 if f is one of our own frames heard back (then forgotten), else 0 */
int ucan_is_own_echo(ucan_t *u, const ucan_frame_t *f);

#endif /* PMSM_UDP_CAN_H */
