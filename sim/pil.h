/*
 * pil.h - the firmware the closed loop runs: compiled into ddrive-sim, or the
 * Cortex-M image itself in QEMU (--pil ELF, processor in the loop: docs/pil.md).
 *
 * fwrun_* stand for fw.h's fw_init, fw_can_rx_isr, fw_can_estop_isr, fw_step (+ fw_background)
 * and fw_get_status. With --pil each goes to the guest over the channel of
 * firmware/board/pil/pil_proto.h, and the guest's HAL calls are answered by
 * this process's hal_sim, so the plant, faults, CAN link, NVM file and logs
 * are the same objects either way.
 */
#ifndef DDRIVE_SIM_PIL_H
#define DDRIVE_SIM_PIL_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <sys/types.h>

#include "fw.h"
#include "hal_sim.h"
#include "opts.h"

#define PIL_QEMU_DEFAULT "qemu-system-arm"   /* $DDRIVE_QEMU overrides */
#define PIL_ICOUNT_SHIFT 7                   /* QEMU -icount shift: 128 ns of virtual time per instruction */

typedef struct pil pil_t;

typedef struct {
    fw_t fw;                  /* the firmware, when it runs in this process */
    pil_t *pil;               /* the guest, with --pil; NULL otherwise */
} fwrun_t;

/* Start the firmware: in this process, or with o->pil_path QEMU on that ELF.
 * Returns 0, or the exit code with the reason on stderr (one line): 2 for bad
 * input (no such ELF, not a PIL image's core, a bad --pil-stats path), 1 when
 * QEMU cannot start or the guest fails. */
__attribute__((warn_unused_result))
int fwrun_init(fwrun_t *r, hal_t *hal, const sim_opts_t *o, uint32_t now_us, uint8_t node_override);

void fwrun_rx(fwrun_t *r, const hal_can_frame_t *f);
void fwrun_estop(fwrun_t *r);

/* One control step; false when the guest failed (reported on stderr). */
__attribute__((warn_unused_result))
bool fwrun_step(fwrun_t *r, uint32_t now_us);

void fwrun_status(const fwrun_t *r, fw_status_t *st);

/* Stop QEMU (the stack high-water mark and instruction counts on stderr). */
void fwrun_close(fwrun_t *r);

/* True when s is a --pil-trigger KIND@MICROSECONDS. */
bool pil_trigger_valid(const char *s);

/* The QEMU machine an ELF's build attributes name (Tag_CPU_arch): "microbit"
 * for ARMv6-M, "mps2-an386" for ARMv7E-M; NULL with a reason in err. */
const char *pil_machine_for(const char *elf, char *err, size_t err_len);

#endif /* DDRIVE_SIM_PIL_H */
