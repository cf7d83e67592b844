// Host emulation of the one-sweep radix sort (kernels/onesweep.cuh), for machines without a
// GPU. One load of this library is one multiprocessor: it runs one block at a time on one
// host thread, every CUDA thread of the block a fiber (ucontext) switched at each barrier,
// __syncthreads a barrier over the block's fibers, a warp's shuffles and matches an exchange
// through per-warp slots between two barriers of the warp, and the kernels' __shared__
// arrays this library's statics. The fibers resume in a shuffled order at every barrier
// (a seed), so that a barrier missing between a block's threads can show. Loading copies
// of the library gives several multiprocessors, each with its own shared memory, running
// blocks at once on the same (host) global memory: blocks are taken from one queue in the
// order the caller gives, so a tile's look-back may meet predecessors still running.
// The fused last pass (onesweepReorderPass<I>D) and findCellStartD (kernels/cellstart.cuh)
// run the same way. tests/emulation/test_onesweep_emulated.py drives it.
#include <ucontext.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <thread>
#include <vector>

#define __device__
#define __forceinline__ inline
#define __global__
#define __launch_bounds__(...)
#define __shared__ static  // one copy for the block's threads, one per multiprocessor
typedef unsigned int uint;
struct uint3 { uint x, y, z; };
static uint3 threadIdx, blockIdx, gridDim;  // threadIdx: the fiber running
using std::min;

// -- fibers: the block's threads on one host thread ----------------------------------------
#define EMU_THREADS 256  // ONESWEEP_THREADS, checked below
#define EMU_STACK (64 * 1024)
struct Fiber {
    ucontext_t context;
    bool done;
    int barrier;           // the barrier it waits at (-1: none)
    unsigned long generation;  // that barrier's generation when it arrived
};
static Fiber fibers[EMU_THREADS];
static std::vector<char> stacks(EMU_THREADS * EMU_STACK);
static ucontext_t scheduler;
static uint running;
static uint arrivedAt[1 + 32];                // barrier 0: the block; 1 + w: warp w
static unsigned long generationOf[1 + 32];
static std::function<void()> body;
static unsigned long seed = 1;
static uint stallPermille = 0;                // of barrier rounds that sleep a while
static std::atomic<unsigned long> waits{0};   // look-back waits on an unpublished tile
static unsigned long blocksRun = 0;           // by this multiprocessor

static void suspend() { swapcontext(&fibers[running].context, &scheduler); }

static void barrierWait(int id, uint count)
{
    unsigned long generation = generationOf[id];
    if (++arrivedAt[id] == count) {  // the last to arrive releases the others
        arrivedAt[id] = 0;
        generationOf[id]++;
        return;
    }
    fibers[running].barrier = id;
    fibers[running].generation = generation;
    suspend();
}

static void fiberMain()
{
    body();
    fibers[running].done = true;
}  // returns to the scheduler through uc_link

static void runBlock()
{
    for (uint t = 0; t < EMU_THREADS; t++) {
        Fiber &f = fibers[t];
        f.done = false;
        f.barrier = -1;
        getcontext(&f.context);
        f.context.uc_stack.ss_sp = stacks.data() + t * EMU_STACK;
        f.context.uc_stack.ss_size = EMU_STACK;
        f.context.uc_link = &scheduler;
        makecontext(&f.context, fiberMain, 0);
    }
    std::fill(arrivedAt, arrivedAt + 33, 0u);
    uint order[EMU_THREADS];
    for (uint t = 0; t < EMU_THREADS; t++) order[t] = t;
    for (;;) {
        for (uint t = EMU_THREADS - 1; t > 0; t--) {  // a fresh order each round
            seed = seed * 6364136223846793005ul + 1442695040888963407ul;
            std::swap(order[t], order[(seed >> 33) % (t + 1)]);
        }
        bool left = false, ran = false;
        for (uint k = 0; k < EMU_THREADS; k++) {
            Fiber &f = fibers[order[k]];
            if (f.done) continue;
            left = true;
            if (f.barrier >= 0 && generationOf[f.barrier] == f.generation) continue;
            f.barrier = -1;
            running = order[k];
            threadIdx = {running, 0, 0};
            ran = true;
            swapcontext(&scheduler, &f.context);
        }
        if (!left) return;
        // other multiprocessors interleave at every barrier; now and then this one stalls,
        // so that a tile may overtake its predecessors
        seed = seed * 6364136223846793005ul + 1442695040888963407ul;
        if ((seed >> 40) % 1000 < stallPermille)
            std::this_thread::sleep_for(std::chrono::milliseconds(20));
        else
            std::this_thread::yield();
        if (!ran) {
            std::fprintf(stderr, "emu_onesweep: the block's threads wait at different barriers\n");
            std::abort();
        }
    }
}

// a look-back's wait: the block's other threads, then the other multiprocessors, go on
#define ONESWEEP_WAIT() (waits++, suspend(), std::this_thread::yield())

static uint warpSlots[32][32];

inline uint __popc(uint x) { return (uint)__builtin_popcount(x); }
inline uint atomicAdd(uint *p, uint v) { return __atomic_fetch_add(p, v, __ATOMIC_SEQ_CST); }
inline void __syncthreads() { barrierWait(0, EMU_THREADS); }
inline void __syncwarp() { barrierWait(1 + (threadIdx.x >> 5), 32); }

inline uint __shfl_up_sync(uint, uint value, int offset)
{
    const uint lane = threadIdx.x & 31, warp = threadIdx.x >> 5;
    warpSlots[warp][lane] = value;
    __syncwarp();
    uint out = lane >= (uint)offset ? warpSlots[warp][lane - offset] : value;
    __syncwarp();  // the slots are written again by the next exchange
    return out;
}

inline uint __match_any_sync(uint, uint value)
{
    const uint lane = threadIdx.x & 31, warp = threadIdx.x >> 5;
    warpSlots[warp][lane] = value;
    __syncwarp();
    uint peers = 0;
    for (uint l = 0; l < 32; l++) peers |= (warpSlots[warp][l] == value ? 1u : 0u) << l;
    __syncwarp();
    return peers;
}

// real.cuh's types, without CUDA's vector headers (its include guard is taken)
#define REAL_CUH
struct float4 { float x, y, z, w; };
typedef float4 real4;

#include "kernels/onesweep.cuh"
#include "kernels/cellstart.cuh"

static_assert(EMU_THREADS == ONESWEEP_THREADS, "one fiber per thread of a block");
static_assert(EMU_THREADS == FIND_CELL_THREADS, "one fiber per thread of a block");

// Runs blocks of `kernel` until the queue is empty: queue[0] is the next entry to take
// (shared by every multiprocessor), order[0 .. grid) the blockIdx of each entry.
template <class Kernel>
static void runBlocks(uint grid, uint *queue, const uint *order, Kernel kernel)
{
    gridDim = {grid, 1, 1};
    body = kernel;
    for (;;) {
        uint entry = atomicAdd(queue, 1u);
        if (entry >= grid) return;
        blockIdx = {order[entry], 0, 0};
        runBlock();
        blocksRun++;
    }
}

extern "C" void emuSeed(unsigned long s, uint stall)
{
    seed = s | 1;
    stallPermille = stall;
}

extern "C" void emuHistogram(uint grid, uint *queue, const uint *order, uint *hist,
                             const uint *keys, uint numKeys, uint numPasses, uint digitBits,
                             uint keyBits)
{
    runBlocks(grid, queue, order, [=] {
        onesweepHistogramD(hist, keys, numKeys, numPasses, digitBits, keyBits);
    });
}

extern "C" void emuScan(uint grid, uint *queue, const uint *order, uint *hist)
{
    runBlocks(grid, queue, order, [=] { onesweepScanD(hist); });
}

extern "C" int emuPass(uint items, uint grid, uint *queue, const uint *order, uint *keysOut,
                       uint *valuesOut, const uint *keysIn, const uint *valuesIn,
                       uint numKeys, const uint *digitStart, uint *status, uint *tileCounter,
                       uint shift, uint numDigits)
{
#define EMU_PASS(I)                                                                         \
    if (items == I) {                                                                       \
        runBlocks(grid, queue, order, [=] {                                                 \
            onesweepPass##I##D(keysOut, valuesOut, keysIn, valuesIn, numKeys, digitStart,   \
                               status, tileCounter, shift, numDigits);                      \
        });                                                                                 \
        return 0;                                                                           \
    }
    EMU_PASS(1)
    EMU_PASS(4)
    EMU_PASS(16)
#undef EMU_PASS
    return -1;  // no kernel of that many items
}

extern "C" int emuReorderPass(uint items, uint grid, uint *queue, const uint *order,
                              uint *keysOut, uint *valuesOut, real4 *sortedPos,
                              real4 *sortedVel, const uint *keysIn, const uint *valuesIn,
                              const real4 *oldPos, const real4 *oldVel, uint numKeys,
                              const uint *digitStart, uint *status, uint *tileCounter,
                              uint shift, uint numDigits)
{
#define EMU_REORDER_PASS(I)                                                                 \
    if (items == I) {                                                                       \
        runBlocks(grid, queue, order, [=] {                                                 \
            onesweepReorderPass##I##D(keysOut, valuesOut, sortedPos, sortedVel, keysIn,     \
                                      valuesIn, oldPos, oldVel, numKeys, digitStart,        \
                                      status, tileCounter, shift, numDigits);               \
        });                                                                                 \
        return 0;                                                                           \
    }
    EMU_REORDER_PASS(1)
    EMU_REORDER_PASS(4)
    EMU_REORDER_PASS(16)
#undef EMU_REORDER_PASS
    return -1;
}

extern "C" void emuFindCellStart(uint grid, uint *queue, const uint *order, uint *cellStart,
                                 uint *cellEnd, const uint *hashes, uint numParticles)
{
    runBlocks(grid, queue, order, [=] {
        findCellStartD(cellStart, cellEnd, hashes, numParticles);
    });
}

extern "C" unsigned long emuWaits() { return waits.load(); }
extern "C" unsigned long emuBlocksRun() { return blocksRun; }
extern "C" uint emuConstant(int which)
{
    const uint values[] = {ONESWEEP_THREADS, ONESWEEP_DIGITS, ONESWEEP_MAX_PASSES,
                           ONESWEEP_MAX_KEYS, ONESWEEP_AGGREGATE, ONESWEEP_PREFIX};
    return values[which];
}
