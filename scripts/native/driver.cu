// Headless driver of NVIDIA's CUDA "Particles" sample, for scripts/bench.py --native.
//
//   particles_native N GRID RADIUS [STEPS [WARMUP [SECONDS [KERNEL_STEPS]]]]
//
// Builds the sample's own ParticleSystem (particleSystem.cpp, bUseOpenGL = false, so the
// positions live in plain device memory), reset(CONFIG_GRID) with the particle radius
// RADIUS and a GRID^3 grid, then:
//   1. prints the checksum of the initial positions read back from the device (the sum of
//      the 4N float words as unsigned 32-bit integers, as bench.py sums ours);
//   2. WARMUP calls of update(0.5), then up to STEPS timed ones, a CUDA event either side
//      of each, in batches of 50 (the host waits only between batches; after 10 steps it
//      stops once 0.7 * SECONDS of wall time have passed), as particles/perf.py times ours;
//   3. KERNEL_STEPS steps through the sample's own wrappers in update()'s order with an
//      event either side of each, the median per wrapper.
// STEPS = 0 prints the initial checksum alone. Lines for bench.py's parse_native:
//   native_init ..., native ..., native_kernels ...
// Built by scripts/native/build.sh against the unmodified sample's files.
#include <cuda_runtime.h>
#include <thrust/version.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "particleSystem.h"  // before the .cuh: it declares SimParams
#include "particleSystem.cuh"

namespace {

const float kDeltaTime = 0.5f;   // the sample's time step (bench.py's DT)
const int kBatch = 50;           // steps between host waits, as perf.time_steps
const int kMinSteps = 10;        // timed steps before the wall-clock budget may stop them
// the sample's byte counts are int (allocateArray, copyArrayToDevice): 16 N must fit
const long kMaxParticles = 0x7fffffffL / 16;

void check(cudaError_t err, const char *what)
{
    if (err != cudaSuccess) {
        fprintf(stderr, "particles_native: %s: %s\n", what, cudaGetErrorString(err));
        exit(1);
    }
}

// The sample's class with what a headless run needs: its radius (the constructor fixes
// 1/64; the cell stays one diameter, as in the constructor) and its protected arrays, so
// that a step can be replayed wrapper by wrapper in update()'s order.
class HeadlessParticleSystem : public ParticleSystem
{
public:
    HeadlessParticleSystem(uint n, uint3 grid, float radius)
        : ParticleSystem(n, grid, false)
    {
        m_params.particleRadius = radius;
        float cell = radius * 2.0f;
        m_params.cellSize = make_float3(cell, cell, cell);
        setParameters(&m_params);
    }

    // the positions as they are on the device (getArray would read m_dPos, unset
    // without OpenGL)
    std::vector<float> devicePositions()
    {
        std::vector<float> out((size_t)m_numParticles * 4);
        check(cudaMemcpy(out.data(), m_cudaPosVBO, out.size() * sizeof(float),
                         cudaMemcpyDeviceToHost), "reading the positions");
        return out;
    }

    // update() without OpenGL, the time of each wrapper (ms) added to `ms`
    void timedUpdate(float dt, cudaEvent_t *ev, std::vector<std::vector<float>> &ms)
    {
        float *dPos = m_cudaPosVBO;
        check(cudaEventRecord(ev[0]), "event");
        setParameters(&m_params);
        check(cudaEventRecord(ev[1]), "event");
        integrateSystem(dPos, m_dVel, dt, m_numParticles);
        check(cudaEventRecord(ev[2]), "event");
        calcHash(m_dGridParticleHash, m_dGridParticleIndex, dPos, m_numParticles);
        check(cudaEventRecord(ev[3]), "event");
        sortParticles(m_dGridParticleHash, m_dGridParticleIndex, m_numParticles);
        check(cudaEventRecord(ev[4]), "event");
        reorderDataAndFindCellStart(m_dCellStart, m_dCellEnd, m_dSortedPos, m_dSortedVel,
                                    m_dGridParticleHash, m_dGridParticleIndex, dPos, m_dVel,
                                    m_numParticles, m_numGridCells);
        check(cudaEventRecord(ev[5]), "event");
        collide(m_dVel, m_dSortedPos, m_dSortedVel, m_dGridParticleIndex, m_dCellStart,
                m_dCellEnd, m_numParticles, m_numGridCells);
        check(cudaEventRecord(ev[6]), "event");
        check(cudaEventSynchronize(ev[6]), "kernel step");
        for (int k = 0; k < 6; k++) {
            float t = 0.0f;
            check(cudaEventElapsedTime(&t, ev[k], ev[k + 1]), "event time");
            ms[k].push_back(t);
        }
    }
};

// Python's statistics.median: the mean of the two middle values of an even count
double median(std::vector<float> v)
{
    if (v.empty()) {
        return NAN;
    }
    std::sort(v.begin(), v.end());
    size_t h = v.size() / 2;
    return v.size() % 2 ? v[h] : 0.5 * ((double)v[h - 1] + (double)v[h]);
}

double seconds_since(std::chrono::steady_clock::time_point t0)
{
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

[[noreturn]] void usage(const char *what)
{
    fprintf(stderr,
            "particles_native: %s; usage: particles_native N GRID RADIUS "
            "[STEPS [WARMUP [SECONDS [KERNEL_STEPS]]]] "
            "(N 1..%ld, GRID a power of two 1..512, RADIUS in (0, 1], STEPS >= 0 (300), "
            "WARMUP >= 0 (10), SECONDS > 0 (60), KERNEL_STEPS >= 0 (20))\n",
            what, kMaxParticles);
    exit(2);
}

long parse_int(const char *text, const char *name, long lo, long hi)
{
    char *end = nullptr;
    long v = strtol(text, &end, 10);
    if (end == text || *end != '\0' || v < lo || v > hi) {
        char msg[160];
        snprintf(msg, sizeof msg, "%s must be an integer in %ld..%ld, got '%s'", name, lo, hi,
                 text);
        usage(msg);
    }
    return v;
}

double parse_real(const char *text, const char *name, double lo, double hi, bool lo_open)
{
    char *end = nullptr;
    double v = strtod(text, &end);
    if (end == text || *end != '\0' || !std::isfinite(v) || v > hi || v < lo ||
        (lo_open && v == lo)) {
        char msg[160];
        snprintf(msg, sizeof msg, "%s must be a number in %s%g, %g], got '%s'", name,
                 lo_open ? "(" : "[", lo, hi, text);
        usage(msg);
    }
    return v;
}

std::string device_word()
{
    int dev = 0;
    cudaDeviceProp prop;
    check(cudaGetDevice(&dev), "cudaGetDevice");
    check(cudaGetDeviceProperties(&prop, dev), "cudaGetDeviceProperties");
    std::string name(prop.name);
    std::replace(name.begin(), name.end(), ' ', '_');  // one word for parse_native
    return name;
}

} // namespace

int main(int argc, char **argv)
{
    if (argc < 4 || argc > 8) {
        usage("expected 3 to 7 arguments");
    }
    uint n = (uint)parse_int(argv[1], "N", 1, kMaxParticles);
    // the cell arrays' byte counts (4 GRID^3) are int as well
    uint grid = (uint)parse_int(argv[2], "GRID", 1, 512);
    if (grid & (grid - 1)) {
        usage("GRID must be a power of two (the sample's hash wraps with & (GRID - 1))");
    }
    float radius = (float)parse_real(argv[3], "RADIUS", 0.0, 1.0, true);
    int steps = argc > 4 ? (int)parse_int(argv[4], "STEPS", 0, 1000000) : 300;
    int warmup = argc > 5 ? (int)parse_int(argv[5], "WARMUP", 0, 1000000) : 10;
    double seconds = argc > 6 ? parse_real(argv[6], "SECONDS", 0.0, 1e6, true) : 60.0;
    int kernel_steps = argc > 7 ? (int)parse_int(argv[7], "KERNEL_STEPS", 0, 1000000) : 20;

    cudaInit(1, argv);  // the sample's device choice; our arguments are not its flags
    auto t0 = std::chrono::steady_clock::now();
    HeadlessParticleSystem ps(n, make_uint3(grid, grid, grid), radius);
    ps.reset(ParticleSystem::CONFIG_GRID);

    std::vector<float> pos = ps.devicePositions();
    unsigned long long checksum = 0;
    for (float x : pos) {
        uint word;
        memcpy(&word, &x, sizeof word);
        checksum += word;
    }
    printf("native_init n=%u grid=%u radius=%.9g init_checksum=%llu setup_s=%.3f\n", n, grid,
           radius, checksum, seconds_since(t0));
    fflush(stdout);
    if (steps == 0) {
        return 0;
    }

    auto start = std::chrono::steady_clock::now();
    for (int i = 0; i < warmup; i++) {
        ps.update(kDeltaTime);
    }
    check(cudaDeviceSynchronize(), "warm-up steps");

    std::vector<cudaEvent_t> ev(2 * kBatch);
    for (auto &e : ev) {
        check(cudaEventCreate(&e), "cudaEventCreate");
    }
    std::vector<float> times;
    while ((int)times.size() < steps) {
        int batch = std::min(kBatch, steps - (int)times.size());
        for (int i = 0; i < batch; i++) {
            check(cudaEventRecord(ev[2 * i]), "event");
            ps.update(kDeltaTime);
            check(cudaEventRecord(ev[2 * i + 1]), "event");
        }
        check(cudaEventSynchronize(ev[2 * batch - 1]), "timed steps");
        for (int i = 0; i < batch; i++) {
            float t = 0.0f;
            check(cudaEventElapsedTime(&t, ev[2 * i], ev[2 * i + 1]), "event time");
            times.push_back(t);
        }
        if ((int)times.size() >= kMinSteps && seconds_since(start) > 0.7 * seconds) {
            break;
        }
    }
    double sum = 0.0;
    for (float t : times) {
        sum += t;
    }
    int cudart = 0;
    check(cudaRuntimeGetVersion(&cudart), "cudaRuntimeGetVersion");
    std::string device = device_word();
    printf("native n=%u grid=%u radius=%.9g steps=%d warmup=%d ms_median=%.6f ms_mean=%.6f "
           "ms_min=%.6f ms_max=%.6f init_checksum=%llu cudart=%d thrust=%d device=%s\n",
           n, grid, radius, (int)times.size(), warmup, median(times), sum / times.size(),
           *std::min_element(times.begin(), times.end()),
           *std::max_element(times.begin(), times.end()), checksum, cudart,
           (int)THRUST_VERSION, device.c_str());
    fflush(stdout);

    std::vector<std::vector<float>> ms(6);
    int done = 0;
    while (done < kernel_steps) {
        ps.timedUpdate(kDeltaTime, ev.data(), ms);
        done++;
        if (done >= 3 && seconds_since(start) > 0.9 * seconds) {
            break;
        }
    }
    if (done > 0) {
        printf("native_kernels steps=%d setParameters=%.6f integrateSystem=%.6f calcHash=%.6f "
               "sortParticles=%.6f reorderDataAndFindCellStart=%.6f collide=%.6f\n",
               done, median(ms[0]), median(ms[1]), median(ms[2]), median(ms[3]), median(ms[4]),
               median(ms[5]));
    }
    std::vector<float> last = ps.devicePositions();
    bool finite = std::all_of(last.begin(), last.end(), [](float x) { return std::isfinite(x); });
    printf("native_end steps_total=%d finite=%d\n", warmup + (int)times.size() + done,
           finite ? 1 : 0);
    for (auto &e : ev) {
        cudaEventDestroy(e);
    }
    if (!finite) {
        fprintf(stderr, "particles_native: positions not finite after %d steps\n",
                warmup + (int)times.size() + done);
        return 1;
    }
    return 0;
}
