#pragma once
// A patient's heart beating on the echo machine (docs/ARCHITECTURE.md §4): the simulator at
// keyframe phases of the cardiac cycle. Each keyframe is the patient at that phase — the label
// map's backward warp (anatomy::HeartMotion::labelsAt) as the medium and the label image, the
// meshes moved by the forward map — with its own scene; keyframe 0 is the end-diastolic
// patient's own simulator. The keyframes are spaced by motion, not by time (the heart moves
// most in ejection and rapid filling), and one of them is end-systole.
//
// The surfaces that never move (every triangle with no vertex inside the moving region at any
// keyframe) are one scene shared by the keyframes; each keyframe's own scene holds the rest.
// A phase renders as its nearest keyframe (by motion). Same patient, parameters, keyframe count
// and phase: the same images, bit for bit. The speckle is anchored in the patient's space, not
// yet in the moving tissue.

#include "anatomy/cardiac_cycle.h"
#include "anatomy/heart_motion.h"
#include "usim/simulator.h"

#include <memory>
#include <vector>

namespace teesim::usim {

inline constexpr int kDefaultHeartKeyframes = 8;
inline constexpr int kMinHeartKeyframes = 2;
inline constexpr int kMaxHeartKeyframes = 32;

class BeatingHeart {
public:
    // Builds the keyframes of `ed`'s patient with `parameters` (on `threads` threads; 0: every
    // core). Throws teesim::Error naming the missing structures for a heart that cannot beat
    // (anatomy::HeartMotion::refusal), or for a keyframe count outside [2, 32].
    BeatingHeart(std::shared_ptr<const Simulator> ed, const anatomy::CardiacParameters& parameters,
                 int keyframes = kDefaultHeartKeyframes, int threads = 0);
    ~BeatingHeart();
    BeatingHeart(const BeatingHeart&) = delete;
    BeatingHeart& operator=(const BeatingHeart&) = delete;

    const anatomy::CardiacCycle& cycle() const { return m_motion->cycle(); }
    const anatomy::HeartMotion& motion() const { return *m_motion; }

    int keyframes() const { return int(m_keyframes.size()); }
    double keyframePhase(int k) const { return m_keyframes.at(size_t(k)).phase; }
    // The keyframe nearest to a phase (wrapped into [0, 1)) by the heart's motion.
    int keyframeAt(double phase) const;
    const Simulator& keyframe(int k) const { return *m_keyframes.at(size_t(k)).simulator; }
    // The simulator that renders a phase: its nearest keyframe's.
    const Simulator& at(double phase) const { return keyframe(keyframeAt(phase)); }

    // The keyframes' own data besides the end-diastolic patient's (label maps, meshes), bytes.
    size_t memoryBytes() const;

    // The same heart imaged with other settings (Simulator::withConfig for every keyframe):
    // nothing is rebuilt. Throws teesim::Error for a config out of range.
    std::shared_ptr<const BeatingHeart> withConfig(const SimulatorConfig& config) const;

private:
    BeatingHeart() = default;
    struct Keyframe {
        double phase = 0;
        double motionMm = 0;  // where it lies on the cycle's motion (motionAt)
        std::shared_ptr<const Simulator> simulator;
    };
    // How far the heart has moved by a phase: the largest step of the sampled surface points,
    // summed over a fine grid of the cycle (mm; 0 at φ = 0, total() at φ = 1).
    double motionAt(double phase) const;
    void measureMotion(const anatomy::Patient& patient);
    std::vector<double> placeKeyframes(int count) const;
    // The still surfaces' scene, and the triangles of each mesh that may move.
    void splitStillSurfaces(const anatomy::Patient& patient);
    std::shared_ptr<const Simulator> buildKeyframe(const Simulator& ed, double phase) const;

    std::shared_ptr<const anatomy::HeartMotion> m_motion;
    std::vector<double> m_motionTable;  // motionAt at the grid's phases, the last the whole cycle's
    std::vector<Keyframe> m_keyframes;
    std::shared_ptr<const EmbreeScene> m_stillScene;
    std::vector<std::vector<Eigen::Vector3i>> m_movingTriangles;  // per mesh of the patient (while the keyframes are built)
};

} // namespace teesim::usim
