/*
 * insn_window: a QEMU TCG plugin that counts guest instructions, for the whole run and for each
 * window between an execution of the instruction at `begin=ADDR` and the next one at `end=ADDR`,
 * and, given `ram_lo=ADDR,ram_hi=ADDR`, the lowest address stored to inside [ram_lo, ram_hi) (with
 * the stack at the top of RAM, a watermark of the peak stack). At exit, into QEMU's log
 * (`-d plugin -D FILE`), one line per window and one for the whole run:
 *   insn_window N insns=COUNT lowest_store=0xADDR
 *   insn_total insns=COUNT lowest_store=0xADDR
 * With `mix=N`, also the instruction mix of window N, one line per mnemonic:
 *   insn_mix MNEMONIC COUNT
 *
 * Debian's qemu-system-arm supports plugins but ships no qemu-plugin.h, so this file declares the
 * part of the plugin API (version 1, QEMU 7.2; unchanged in later versions) that it uses.
 * Build: gcc -shared -fPIC -O2 -o insn_window.so insn_window.c
 * Run:   qemu-system-arm ... -d plugin -D log.txt \
 *             -plugin ./insn_window.so,begin=0x...,end=0x...,ram_lo=0x...,ram_hi=0x...
 * All arguments are optional. Thumb symbol addresses may be given with their low bit set.
 */
#include <inttypes.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef uint64_t qemu_plugin_id_t;
typedef uint32_t qemu_plugin_meminfo_t;
typedef struct {
    const char *target_name;
    struct { int min; int cur; } version;
    bool system_emulation;
    union { struct { int smp_vcpus; int max_vcpus; } system; };
} qemu_info_t;
struct qemu_plugin_tb;
struct qemu_plugin_insn;
enum qemu_plugin_cb_flags { QEMU_PLUGIN_CB_NO_REGS, QEMU_PLUGIN_CB_R_REGS, QEMU_PLUGIN_CB_RW_REGS };
enum qemu_plugin_mem_rw { QEMU_PLUGIN_MEM_R = 1, QEMU_PLUGIN_MEM_W, QEMU_PLUGIN_MEM_RW };
typedef void (*qemu_plugin_udata_cb_t)(qemu_plugin_id_t id, void *userdata);
typedef void (*qemu_plugin_vcpu_udata_cb_t)(unsigned int vcpu_index, void *userdata);
typedef void (*qemu_plugin_vcpu_tb_trans_cb_t)(qemu_plugin_id_t id, struct qemu_plugin_tb *tb);
typedef void (*qemu_plugin_vcpu_mem_cb_t)(unsigned int vcpu_index, qemu_plugin_meminfo_t info,
                                          uint64_t vaddr, void *userdata);
void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id, qemu_plugin_vcpu_tb_trans_cb_t cb);
void qemu_plugin_register_vcpu_tb_exec_cb(struct qemu_plugin_tb *tb, qemu_plugin_vcpu_udata_cb_t cb,
                                          enum qemu_plugin_cb_flags flags, void *userdata);
void qemu_plugin_register_vcpu_insn_exec_cb(struct qemu_plugin_insn *insn,
                                            qemu_plugin_vcpu_udata_cb_t cb,
                                            enum qemu_plugin_cb_flags flags, void *userdata);
void qemu_plugin_register_vcpu_mem_cb(struct qemu_plugin_insn *insn, qemu_plugin_vcpu_mem_cb_t cb,
                                      enum qemu_plugin_cb_flags flags, enum qemu_plugin_mem_rw rw,
                                      void *userdata);
void qemu_plugin_register_atexit_cb(qemu_plugin_id_t id, qemu_plugin_udata_cb_t cb, void *userdata);
size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *tb);
struct qemu_plugin_insn *qemu_plugin_tb_get_insn(const struct qemu_plugin_tb *tb, size_t idx);
uint64_t qemu_plugin_insn_vaddr(const struct qemu_plugin_insn *insn);
char *qemu_plugin_insn_disas(const struct qemu_plugin_insn *insn);
bool qemu_plugin_mem_is_store(qemu_plugin_meminfo_t info);
void qemu_plugin_outs(const char *string);

__attribute__((visibility("default"))) int qemu_plugin_version = 1;

#define MAX_WINDOWS 64
static uint64_t begin_pc, end_pc, ram_lo, ram_hi;
static bool counting;
static unsigned windows;
static uint64_t insns[MAX_WINDOWS], lowest[MAX_WINDOWS];
static uint64_t total_insns, total_lowest = UINT64_MAX;
#define MAX_MNEMONICS 256
static bool mix_enabled;
static unsigned mix_window;
static unsigned mnemonics;
static char mnemonic[MAX_MNEMONICS][16];
static uint64_t mix[MAX_MNEMONICS];

/* The TB callback runs before the callbacks of the TB's instructions: a window counts the TBs
 * that start after `begin`'s instruction and includes the TB that holds `end`. The markers are
 * one-instruction functions (`bx lr`), so the count is exact to one instruction. */
static void tb_exec(unsigned int vcpu, void *n_insns)
{
    total_insns += (uintptr_t)n_insns;
    if (counting) {
        insns[windows] += (uintptr_t)n_insns;
    }
}

static void mark(unsigned int vcpu, void *is_begin)
{
    if (is_begin && !counting && windows < MAX_WINDOWS) {
        counting = true;
        lowest[windows] = ram_hi;
    } else if (!is_begin && counting) {
        counting = false;
        windows++;
    }
}

static void mem_access(unsigned int vcpu, qemu_plugin_meminfo_t info, uint64_t vaddr, void *u)
{
    if (!qemu_plugin_mem_is_store(info) || vaddr < ram_lo || vaddr >= ram_hi) {
        return;
    }
    if (vaddr < total_lowest) {
        total_lowest = vaddr;
    }
    if (counting && vaddr < lowest[windows]) {
        lowest[windows] = vaddr;
    }
}

static void mix_count(unsigned int vcpu, void *id)
{
    if (counting && windows == mix_window) {
        mix[(uintptr_t)id]++;
    }
}

/* The mnemonic's slot (the first word of the disassembly), or the last slot when the table is
 * full; the slot is filled in at translation time, so the table is never written while counting. */
static uintptr_t mnemonic_id(const struct qemu_plugin_insn *insn)
{
    char *text = qemu_plugin_insn_disas(insn);
    char word[16] = "?";
    if (text) {
        sscanf(text, "%15s", word);
        free(text);
    }
    for (unsigned i = 0; i < mnemonics; i++) {
        if (!strcmp(mnemonic[i], word)) {
            return i;
        }
    }
    if (mnemonics == MAX_MNEMONICS) {
        return MAX_MNEMONICS - 1;
    }
    strcpy(mnemonic[mnemonics], word);
    return mnemonics++;
}

static void tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    size_t n = qemu_plugin_tb_n_insns(tb);
    qemu_plugin_register_vcpu_tb_exec_cb(tb, tb_exec, QEMU_PLUGIN_CB_NO_REGS, (void *)(uintptr_t)n);
    for (size_t i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        uint64_t pc = qemu_plugin_insn_vaddr(insn);
        if (begin_pc && end_pc && (pc == begin_pc || pc == end_pc)) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, mark, QEMU_PLUGIN_CB_NO_REGS,
                                                   (void *)(uintptr_t)(pc == begin_pc));
        }
        if (mix_enabled) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, mix_count, QEMU_PLUGIN_CB_NO_REGS,
                                                   (void *)mnemonic_id(insn));
        }
        if (ram_hi > ram_lo) {
            qemu_plugin_register_vcpu_mem_cb(insn, mem_access, QEMU_PLUGIN_CB_NO_REGS,
                                             QEMU_PLUGIN_MEM_W, NULL);
        }
    }
}

static void at_exit(qemu_plugin_id_t id, void *u)
{
    char line[128];
    for (unsigned w = 0; w < windows; w++) {
        snprintf(line, sizeof line, "insn_window %u insns=%" PRIu64 " lowest_store=0x%08" PRIx64 "\n",
                 w, insns[w], lowest[w]);
        qemu_plugin_outs(line);
    }
    for (unsigned i = 0; i < mnemonics; i++) {
        if (mix[i]) {
            snprintf(line, sizeof line, "insn_mix %s %" PRIu64 "\n", mnemonic[i], mix[i]);
            qemu_plugin_outs(line);
        }
    }
    snprintf(line, sizeof line, "insn_total insns=%" PRIu64 " lowest_store=0x%08" PRIx64 "\n",
             total_insns, total_lowest == UINT64_MAX ? ram_hi : total_lowest);
    qemu_plugin_outs(line);
}

__attribute__((visibility("default"))) int qemu_plugin_install(qemu_plugin_id_t id,
                                                               const qemu_info_t *info, int argc,
                                                               char **argv)
{
    for (int i = 0; i < argc; i++) {
        char *eq = strchr(argv[i], '=');
        if (!eq) {
            return -1;
        }
        uint64_t value = strtoull(eq + 1, NULL, 0);
        size_t len = (size_t)(eq - argv[i]);
        if (len == 5 && !strncmp(argv[i], "begin", len)) begin_pc = value & ~1ull;
        else if (len == 3 && !strncmp(argv[i], "end", len)) end_pc = value & ~1ull;
        else if (len == 6 && !strncmp(argv[i], "ram_lo", len)) ram_lo = value;
        else if (len == 6 && !strncmp(argv[i], "ram_hi", len)) ram_hi = value;
        else if (len == 3 && !strncmp(argv[i], "mix", len)) mix_enabled = true, mix_window = value;
        else return -1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, tb_trans);
    qemu_plugin_register_atexit_cb(id, at_exit, NULL);
    return 0;
}
