/* QEMU TCG plugin: counts guest instructions between deckmark's markers, per guest thread.
 *
 *   qemu-arm -plugin armcost_plugin.so,out=FILE[,per_vcpu=1],seg_begin=A,seg_end=A,task_begin=A,task_end=A,phase_end=A \
 *            -d plugin DRIVER ...
 *
 * Every translation block adds its instruction count when it executes. By default that is an
 * inline add to one counter, compiled into the translated code (a few percent over plain
 * qemu-arm); it is exact for a single guest thread, which is what the tasks build runs.
 * With per_vcpu=1 each block instead calls back into the plugin to add to the executing
 * vCPU's (guest thread's) own counter: exact per thread, but slower (QEMU 7.2 has no
 * per-vCPU inline counters). Blocks that start at a marker address also get a callback,
 * which records the counters. Output lines (one per event, flushed, so a killed run keeps what it
 * counted):
 *   S K V:N V:N ...   segment K ended; N instructions by vCPU V since the segment began
 *   T N               one task took N instructions (on the vCPU that ran it)
 *   P                 a workerpool phase ended
 *
 * Debian's QEMU 7.2 ships no qemu-plugin.h, so the few API entries used are declared here
 * (plugin API version 1, as in that release).
 */
#include <inttypes.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define EXPORT __attribute__((visibility("default")))

typedef uint64_t qemu_plugin_id_t;
typedef struct qemu_info_t qemu_info_t;
struct qemu_plugin_tb;

enum qemu_plugin_op {
    QEMU_PLUGIN_INLINE_ADD_U64,
};

enum qemu_plugin_cb_flags {
    QEMU_PLUGIN_CB_NO_REGS,
    QEMU_PLUGIN_CB_R_REGS,
    QEMU_PLUGIN_CB_RW_REGS,
};

typedef void (*qemu_plugin_vcpu_udata_cb_t)(unsigned int vcpu_index, void *userdata);
typedef void (*qemu_plugin_vcpu_tb_trans_cb_t)(qemu_plugin_id_t id, struct qemu_plugin_tb *tb);
typedef void (*qemu_plugin_udata_cb_t)(qemu_plugin_id_t id, void *userdata);

void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id, qemu_plugin_vcpu_tb_trans_cb_t cb);
void qemu_plugin_register_vcpu_tb_exec_cb(struct qemu_plugin_tb *tb, qemu_plugin_vcpu_udata_cb_t cb,
                                          enum qemu_plugin_cb_flags flags, void *userdata);
void qemu_plugin_register_vcpu_tb_exec_inline(struct qemu_plugin_tb *tb, enum qemu_plugin_op op, void *ptr,
                                              uint64_t imm);
typedef void (*qemu_plugin_vcpu_simple_cb_t)(qemu_plugin_id_t id, unsigned int vcpu_index);
void qemu_plugin_register_vcpu_init_cb(qemu_plugin_id_t id, qemu_plugin_vcpu_simple_cb_t cb);
size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *tb);
uint64_t qemu_plugin_tb_vaddr(const struct qemu_plugin_tb *tb);
void qemu_plugin_register_atexit_cb(qemu_plugin_id_t id, qemu_plugin_udata_cb_t cb, void *userdata);

EXPORT int qemu_plugin_version = 1;

#define MAX_VCPUS 256

enum marker { SEG_BEGIN, SEG_END, TASK_BEGIN, TASK_END, PHASE_END, NMARKERS };
static const char *MARKER_NAMES[NMARKERS] = { "seg_begin", "seg_end", "task_begin", "task_end", "phase_end" };

static uint64_t marker_addr[NMARKERS];
static uint64_t counts[MAX_VCPUS];      /* each written only by its own vCPU thread */
static int per_vcpu;                    /* 0: inline adds to counts[0] (one guest thread) */
static unsigned nvcpus;
static uint64_t seg_base[MAX_VCPUS];
static uint64_t task_base[MAX_VCPUS];
static int nsegments;
static FILE *out;
static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;

static void on_tb_exec(unsigned int vcpu, void *udata)
{
    counts[vcpu < MAX_VCPUS ? vcpu : MAX_VCPUS - 1] += (uint64_t) (uintptr_t) udata;
}

static void on_marker(unsigned int vcpu, void *udata)
{
    enum marker m = (enum marker) (uintptr_t) udata;
    if (vcpu >= MAX_VCPUS)
        vcpu = MAX_VCPUS - 1;
    pthread_mutex_lock(&lock);
    switch (m) {
    case SEG_BEGIN:
        /* other threads are parked on a condition variable here, so their counters are still */
        memcpy(seg_base, counts, sizeof(counts));
        break;
    case SEG_END:
        fprintf(out, "S %d", nsegments++);
        /* all vCPUs: worker threads never run a marker themselves */
        for (unsigned v = 0; v < MAX_VCPUS; v++)
            if (counts[v] != seg_base[v])
                fprintf(out, " %u:%" PRIu64, v, counts[v] - seg_base[v]);
        fprintf(out, "\n");
        fflush(out);
        break;
    case TASK_BEGIN:
        task_base[vcpu] = counts[vcpu];
        break;
    case TASK_END:
        fprintf(out, "T %" PRIu64 "\n", counts[vcpu] - task_base[vcpu]);
        break;
    case PHASE_END:
        fprintf(out, "P\n");
        break;
    default:
        break;
    }
    pthread_mutex_unlock(&lock);
}

static void on_tb_trans(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void) id;
    uint64_t vaddr = qemu_plugin_tb_vaddr(tb);
    for (int m = 0; m < NMARKERS; m++)
        if (marker_addr[m] != 0 && vaddr == marker_addr[m])
            qemu_plugin_register_vcpu_tb_exec_cb(tb, on_marker, QEMU_PLUGIN_CB_NO_REGS, (void *) (uintptr_t) m);
    if (per_vcpu)
        qemu_plugin_register_vcpu_tb_exec_cb(tb, on_tb_exec, QEMU_PLUGIN_CB_NO_REGS,
                                             (void *) (uintptr_t) qemu_plugin_tb_n_insns(tb));
    else
        qemu_plugin_register_vcpu_tb_exec_inline(tb, QEMU_PLUGIN_INLINE_ADD_U64, &counts[0],
                                                 qemu_plugin_tb_n_insns(tb));
}

static void on_vcpu_init(qemu_plugin_id_t id, unsigned int vcpu)
{
    (void) id;
    (void) vcpu;
    pthread_mutex_lock(&lock);
    /* the shared inline counter is only exact while one guest thread runs */
    if (++nvcpus == 2 && !per_vcpu && out != NULL)
        fprintf(out, "W more than one guest thread: counts need per_vcpu=1\n");
    pthread_mutex_unlock(&lock);
}

static void on_plugin_exit(qemu_plugin_id_t id, void *udata)
{
    (void) id;
    (void) udata;
    pthread_mutex_lock(&lock);
    if (out != NULL) {
        uint64_t total = 0;
        for (unsigned v = 0; v < MAX_VCPUS; v++)
            total += counts[v];
        fprintf(out, "E %" PRIu64 "\n", total);
        fclose(out);
        out = NULL;
    }
    pthread_mutex_unlock(&lock);
}

EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info, int argc, char **argv)
{
    (void) info;
    const char *path = NULL;
    for (int i = 0; i < argc; i++) {
        const char *eq = strchr(argv[i], '=');
        if (eq == NULL) {
            fprintf(stderr, "armcost_plugin: argument without '=': %s\n", argv[i]);
            return -1;
        }
        size_t klen = (size_t) (eq - argv[i]);
        if (klen == 3 && strncmp(argv[i], "out", 3) == 0) {
            path = eq + 1;
            continue;
        }
        if (klen == 8 && strncmp(argv[i], "per_vcpu", 8) == 0) {
            per_vcpu = atoi(eq + 1) != 0;
            continue;
        }
        int known = 0;
        for (int m = 0; m < NMARKERS; m++) {
            if (strlen(MARKER_NAMES[m]) == klen && strncmp(argv[i], MARKER_NAMES[m], klen) == 0) {
                /* Thumb functions' symbols carry bit 0; translation blocks start at the even address */
                marker_addr[m] = strtoull(eq + 1, NULL, 0) & ~(uint64_t) 1;
                known = 1;
            }
        }
        if (!known) {
            fprintf(stderr, "armcost_plugin: unknown argument: %s\n", argv[i]);
            return -1;
        }
    }
    if (path == NULL) {
        fprintf(stderr, "armcost_plugin: needs out=FILE\n");
        return -1;
    }
    out = fopen(path, "w");
    if (out == NULL) {
        fprintf(stderr, "armcost_plugin: cannot write %s\n", path);
        return -1;
    }
    qemu_plugin_register_vcpu_init_cb(id, on_vcpu_init);
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_tb_trans);
    qemu_plugin_register_atexit_cb(id, on_plugin_exit, NULL);
    return 0;
}
