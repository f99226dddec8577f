/*
 * uml-xstate-shim.c - LD_PRELOAD shim that lets Debian's user-mode-linux 6.1
 * run on hosts whose XSAVE area is larger than UML's own (e.g. Intel AMX).
 *
 * UML saves and restores its processes' FPU state with
 * ptrace(PTRACE_SETREGSET, pid, NT_X86_XSTATE, iov) using a fixed-size buffer.
 * The host kernel accepts an XSTATE write only when it covers the whole XSAVE
 * area (arch/x86/kernel/fpu/regset.c: count != fpu_user_cfg.max_size -> EFAULT),
 * so on such a host every write fails and the guest's init dies with
 * "ptrace set fp regs failed, errno = 14". This shim widens a short write: it
 * reads the task's current full area, overlays UML's (prefix) buffer, and
 * writes the full area back. Other requests pass through unchanged.
 * Built and used only by tools/vcan-run.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <elf.h>
#include <stdarg.h>
#include <string.h>
#include <sys/ptrace.h>
#include <sys/types.h>
#include <sys/uio.h>

#ifndef NT_X86_XSTATE
#define NT_X86_XSTATE 0x202
#endif

typedef long (*ptrace_fn)(int, pid_t, void *, void *);

long ptrace(enum __ptrace_request request, ...)
{
    static ptrace_fn real;
    static unsigned char full[64 * 1024]; /* UML calls ptrace from one thread */
    va_list ap;
    va_start(ap, request);
    pid_t pid = va_arg(ap, pid_t);
    void *addr = va_arg(ap, void *);
    void *data = va_arg(ap, void *);
    va_end(ap);

    if (!real)
        real = (ptrace_fn)dlsym(RTLD_NEXT, "ptrace");

    if ((int)request == PTRACE_SETREGSET && (unsigned long)addr == NT_X86_XSTATE && data) {
        struct iovec *iov = data;
        struct iovec whole = { full, sizeof full };
        if (real(PTRACE_GETREGSET, pid, addr, &whole) == 0 && whole.iov_len > iov->iov_len) {
            memcpy(full, iov->iov_base, iov->iov_len);
            return real(PTRACE_SETREGSET, pid, addr, &whole);
        }
    }
    return real((int)request, pid, addr, data);
}
