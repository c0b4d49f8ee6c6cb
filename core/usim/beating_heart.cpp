// The simulator at keyframe phases of a patient's cardiac cycle (beating_heart.h).
#include "usim/beating_heart.h"

#include "common/error.h"
#include "usim/embree_scene.h"
#include "usim/tissue_anchor.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>
#include <utility>

namespace teesim::usim {

namespace {
constexpr int kMotionGridPhases = 128;     // the grid the cycle's motion is measured on
constexpr size_t kMotionSampleStride = 37; // every this-many-th mesh vertex is a sampled surface point

double wrapPhase(double phase) {
    if (!std::isfinite(phase)) throw Error("cardiac phase " + std::to_string(phase) + " is not a number in [0, 1)");
    const double w = phase - std::floor(phase);
    return w >= 1.0 ? 0.0 : w;
}
} // namespace

BeatingHeart::BeatingHeart(std::shared_ptr<const Simulator> ed, const anatomy::CardiacParameters& parameters, int keyframes,
                           int threads) {
    if (!ed) throw Error("BeatingHeart: no simulator");
    if (keyframes < kMinHeartKeyframes || keyframes > kMaxHeartKeyframes)
        throw Error("heart keyframes " + std::to_string(keyframes) + ": must be in [" + std::to_string(kMinHeartKeyframes) + ", " +
                    std::to_string(kMaxHeartKeyframes) + "]");
    const anatomy::Patient& patient = ed->patient();
    m_motion = std::make_shared<const anatomy::HeartMotion>(patient, parameters);  // throws the refusal's reason
    measureMotion(patient);
    const std::vector<double> phases = placeKeyframes(keyframes);
    m_keyframes.resize(phases.size());
    for (size_t k = 0; k < phases.size(); ++k) m_keyframes[k] = {phases[k], motionAt(phases[k]), nullptr};
    m_keyframes[0].simulator = ed;
    splitStillSurfaces(patient);
    // Each keyframe is built on its own: the same whatever the thread count.
    const int workers = std::clamp(threads > 0 ? threads : int(std::thread::hardware_concurrency()), 1, keyframes - 1);
    std::atomic<size_t> next{1};
    std::exception_ptr failure;
    std::atomic<bool> failed{false};
    auto work = [&] {
        for (size_t k; (k = next++) < m_keyframes.size() && !failed;) {
            try {
                m_keyframes[k].simulator = buildKeyframe(*ed, m_keyframes[k].phase);
            } catch (...) {
                if (!failed.exchange(true)) failure = std::current_exception();
            }
        }
    };
    std::vector<std::thread> pool;
    for (int i = 1; i < workers; ++i) pool.emplace_back(work);
    work();
    for (auto& t : pool) t.join();
    if (failure) std::rethrow_exception(failure);
    m_movingTriangles.clear();
}

std::shared_ptr<const BeatingHeart> BeatingHeart::withConfig(const SimulatorConfig& config) const {
    std::shared_ptr<BeatingHeart> h(new BeatingHeart());
    h->m_motion = m_motion;
    h->m_motionTable = m_motionTable;
    h->m_stillScene = m_stillScene;
    h->m_keyframes = m_keyframes;
    for (Keyframe& k : h->m_keyframes) k.simulator = k.simulator->withConfig(config);
    return h;
}

BeatingHeart::~BeatingHeart() = default;

void BeatingHeart::measureMotion(const anatomy::Patient& patient) {
    std::vector<Vec3> samples;
    size_t i = 0;
    for (const auto& mesh : patient.meshes())
        for (const auto& v : mesh.verticesMm)
            if (i++ % kMotionSampleStride == 0) samples.push_back(v.cast<double>());
    std::vector<Vec3> last = samples;
    m_motionTable.assign(kMotionGridPhases + 1, 0.0);
    for (int g = 1; g <= kMotionGridPhases; ++g) {
        const anatomy::HeartMotion::Frame f = m_motion->frame(double(g) / kMotionGridPhases);
        double step = 0;
        for (size_t s = 0; s < samples.size(); ++s) {
            const Vec3 p = f.moves(samples[s]) ? f.displace(samples[s]) : samples[s];
            step = std::max(step, (p - last[s]).norm());
            last[s] = p;
        }
        m_motionTable[size_t(g)] = m_motionTable[size_t(g - 1)] + step;
    }
}

double BeatingHeart::motionAt(double phase) const {
    const double x = wrapPhase(phase) * kMotionGridPhases;
    const int g = std::min(int(x), kMotionGridPhases - 1);
    const double t = x - g;
    return (1 - t) * m_motionTable[size_t(g)] + t * m_motionTable[size_t(g + 1)];
}

std::vector<double> BeatingHeart::placeKeyframes(int count) const {
    // End-diastole and end-systole are keyframes; the others split systole and diastole by their
    // share of the motion, each part's keyframes at equal steps of motion.
    const double es = cycle().phaseAt(cycle().timing().ejectionEndS);
    const double total = m_motionTable.back(), systole = motionAt(es);
    const int inSystole = std::clamp(int(std::lround(count * systole / std::max(total, 1e-9))), 1, count - 1);
    auto phaseOfMotion = [&](double m) {  // the inverse of motionAt (it never decreases)
        double lo = 0, hi = 1;
        for (int it = 0; it < 50; ++it) (motionAt(0.5 * (lo + hi)) < m ? lo : hi) = 0.5 * (lo + hi);
        return 0.5 * (lo + hi);
    };
    std::vector<double> phases;
    for (int k = 0; k < inSystole; ++k) phases.push_back(k == 0 ? 0.0 : phaseOfMotion(systole * k / inSystole));
    const int inDiastole = count - inSystole;
    for (int k = 0; k < inDiastole; ++k)
        phases.push_back(k == 0 ? es : phaseOfMotion(systole + (total - systole) * k / inDiastole));
    return phases;
}

int BeatingHeart::keyframeAt(double phase) const {
    const double m = motionAt(phase), total = m_motionTable.back();
    int best = 0;
    double bestGap = total + 1;
    for (size_t k = 0; k < m_keyframes.size(); ++k) {
        const double d = std::abs(m - m_keyframes[k].motionMm);
        const double gap = std::min(d, total - d);  // the cycle wraps: its end is the next R wave
        if (gap < bestGap) bestGap = gap, best = int(k);
    }
    return best;
}

void BeatingHeart::splitStillSurfaces(const anatomy::Patient& patient) {
    std::vector<anatomy::HeartMotion::Frame> frames;
    for (size_t k = 1; k < m_keyframes.size(); ++k) frames.push_back(m_motion->frame(m_keyframes[k].phase));
    std::vector<anatomy::TriangleMesh> still;
    m_movingTriangles.clear();
    for (const auto& mesh : patient.meshes()) {
        std::vector<char> moves(mesh.verticesMm.size(), 0);
        for (size_t v = 0; v < moves.size(); ++v)
            for (const auto& f : frames) moves[v] |= char(f.moves(mesh.verticesMm[v].cast<double>()));
        anatomy::TriangleMesh s{mesh.label, mesh.verticesMm, {}};
        auto& moving = m_movingTriangles.emplace_back();
        for (const auto& t : mesh.triangles) (moves[size_t(t[0])] || moves[size_t(t[1])] || moves[size_t(t[2])] ? moving : s.triangles).push_back(t);
        if (!s.triangles.empty()) still.push_back(std::move(s));
    }
    m_stillScene = std::make_shared<const EmbreeScene>(still, SceneQuality::Medium);
}

std::shared_ptr<const Simulator> BeatingHeart::buildKeyframe(const Simulator& edSim, double phase) const {
    const anatomy::Patient& p = edSim.patient();
    const anatomy::HeartMotion::Frame f = m_motion->frame(phase);
    std::vector<anatomy::TriangleMesh> meshes = p.meshes(), moving;
    for (size_t m = 0; m < meshes.size(); ++m) {
        for (auto& v : meshes[m].verticesMm)
            if (const Vec3 e = v.cast<double>(); f.moves(e)) v = f.displace(e).cast<float>();
        if (!m_movingTriangles[m].empty()) moving.push_back({meshes[m].label, meshes[m].verticesMm, m_movingTriangles[m]});
    }
    auto scene = std::make_shared<const EmbreeScene>(moving, SceneQuality::Medium, m_stillScene);
    moving.clear();
    // The speckle rides with the tissue: over the moving region, each point's end-diastolic one.
    const anatomy::HeartMotion::Box box = m_motion->movingBox();
    const anatomy::LabelVolume& ed = p.labels();
    const Vec3 lo = ed.originMm + box.lo.cast<double>().cwiseProduct(ed.spacingMm);
    const Vec3 hi = ed.originMm + box.hi.cast<double>().cwiseProduct(ed.spacingMm);
    auto anchor = std::make_shared<const TissueAnchor>(lo, hi, kTissueAnchorSpacingMm, [&f](const Vec3& q, const Vec3& guess) { return f.invertNear(q, guess); });
    auto atPhase = std::make_shared<const anatomy::Patient>(p.id(), m_motion->labelsAt(phase), std::move(meshes), p.oesophagus(),
                                                            p.landmarks(), p.huVoxels());
    return std::make_shared<const Simulator>(std::move(atPhase), edSim.config(), anatomy::TissueTable::defaultTable(), std::move(scene),
                                             std::move(anchor));
}

size_t BeatingHeart::memoryBytes() const {
    size_t bytes = 0;
    for (size_t k = 1; k < m_keyframes.size(); ++k) bytes += m_keyframes[k].simulator->patient().memoryBytes();
    return bytes;
}

} // namespace teesim::usim
