#pragma once
// A replay buffer of whole trajectories for goal-conditioned contrastive RL (docs/ARCHITECTURE.md
// §6), tagged by patient so that batches can be drawn with contrastive patient
// batching (CPB).
//
// Life of a trajectory: beginTrajectory() -> addStep() x L -> endTrajectory(). Steps of an
// open trajectory are staged privately and only enter the sampleable ring when the
// trajectory ends, so that a trajectory always occupies one contiguous (circular) run of
// ring slots and FIFO eviction can drop whole oldest trajectories without ever touching one
// an actor is still writing. Trajectories that end with fewer than 2 steps have no
// (o_t, o_T > t) pair and are dropped.
//
// Thread safety: every public member may be called concurrently from any thread (several
// actors, each with its own open trajectory, plus a learner that samples). One mutex guards
// everything; sample() copies its rows into the batch under it.

#include "common/rng.h"

#include <cstddef>
#include <cstdint>
#include <deque>
#include <iosfwd>
#include <map>
#include <memory>
#include <mutex>
#include <unordered_map>
#include <vector>

namespace teesim::rl {

inline constexpr int kActionDim = 5;  // the 5 probe motions, each in [-1, 1]
inline constexpr int kPoseDim = 12;   // transducer origin xyz, then its 3x3 rotation row-major

struct ReplayConfig {
    int observationSize = 64;       // side of the square uint8 observation (and goal) images, pixels
    size_t capacitySteps = 200000;  // steps kept in the ring; whole oldest trajectories are evicted beyond it
    // Each step also stores a twin image: the same probe state seen in another patient
    // (env::EnvConfig::twinImages), which sample() can put in place of a row's positive goal.
    bool twinImages = false;
    // Each step also stores the simulator's expert's action towards the trajectory's commanded
    // goal (probe::expertAction, in action units): the imitation label of the state the
    // policy visited (DAgger), which sample() returns with the trajectory's goal image.
    bool expertLabels = false;
    void validate() const;
};

// One CRL training batch of N rows; row i is (o_t, a_t, o_T) from one trajectory.
struct ReplayBatch {
    int size = 0;                        // N
    int imageSide = 0;                   // S
    std::vector<uint8_t> observations;   // [N, S, S] o_t
    std::vector<uint8_t> goals;          // [N, S, S] o_T, the future observation (positive goal)
    std::vector<float> actions;          // [N, 5] a_t
    std::vector<float> poses;            // [N, 12] transducer pose at t
    std::vector<float> nextPoses;        // [N, 12] transducer pose at t + 1
    std::vector<float> goalPoses;        // [N, 12] the trajectory's commanded goal pose (baselines' rewards)
    std::vector<int> patient;            // [N]
    std::vector<uint64_t> trajectory;    // [N] trajectory id
    std::vector<int> t;                  // [N] step of o_t within its trajectory
    std::vector<int> T;                  // [N] step of o_T, t < T <= last step of the same trajectory
    std::vector<uint8_t> twinGoal;       // [N] 1 where the goal is o_T's twin image (another patient's), else 0
    // With ReplayConfig::expertLabels (else empty): the trajectory's commanded goal image and the
    // expert's action from o_t towards it.
    std::vector<uint8_t> commandGoals;   // [N, S, S]
    std::vector<float> expertActions;    // [N, 5]
};

class ReplayBuffer {
public:
    explicit ReplayBuffer(ReplayConfig config);
    // Moves are for load(); not while other threads use either buffer.
    ReplayBuffer(ReplayBuffer&& other) noexcept;
    ReplayBuffer& operator=(ReplayBuffer&& other) noexcept;
    ReplayBuffer(const ReplayBuffer&) = delete;
    ReplayBuffer& operator=(const ReplayBuffer&) = delete;
    ~ReplayBuffer();

    const ReplayConfig& config() const { return m_config; }

    // Opens a trajectory of `patient` towards the goal (goalImage: S*S bytes, contiguous).
    // Returns its id; ids increase monotonically over the buffer's life (and across save/load).
    uint64_t beginTrajectory(int patient, const uint8_t* goalImage, const float goalPose[kPoseDim]);
    // Appends step t = (number of steps so far): image o_t (S*S bytes), the action a_t taken
    // from it (each component in [-1, 1]), the transducer pose at o_t and, with
    // ReplayConfig::twinImages (then required, else it must be null), o_t's twin image, and
    // with ReplayConfig::expertLabels (likewise) the expert's action from o_t towards the
    // commanded goal. Throws teesim::Error for an unknown or ended id, a bad action or label, a
    // missing or unexpected twin image or label, or a trajectory longer than capacitySteps.
    void addStep(uint64_t trajectory, const uint8_t* image, const float action[kActionDim],
                 const float pose[kPoseDim], const uint8_t* twinImage = nullptr, const float* expertAction = nullptr);
    // Closes the trajectory and makes it sampleable (evicting the oldest ones as needed);
    // one with fewer than 2 steps is dropped. Throws teesim::Error for an unknown id.
    void endTrajectory(uint64_t trajectory);

    // Counts over ended, stored (= sampleable) trajectories only.
    size_t size() const;             // steps
    size_t trajectoryCount() const;
    size_t patientCount() const;     // distinct patients
    size_t openTrajectoryCount() const;

    // Copies a stored trajectory's goal image (S*S bytes) and goal pose; false if the id is
    // not stored (still open, dropped, evicted or never issued). Either pointer may be null.
    bool trajectoryGoal(uint64_t trajectory, uint8_t* goalImage, float goalPose[kPoseDim]) const;

    // Draws a CRL batch of batchSize rows. Each row picks a transition (trajectory, t) with
    // t < last step, then its positive goal T = min(t + k, last) with
    //   k ~ Geometric(1 - gamma) on {1, 2, ...}:  P(k) = (1 - gamma) gamma^(k-1),  E[k] = 1/(1-gamma)
    // (gamma = 0 gives k = 1), so T never leaves the row's trajectory.
    //  - patientsPerBatch = 0 (CRL-D): transitions uniform over the whole buffer.
    //  - patientsPerBatch = P >= 1 (CPB): P distinct patients uniform among those stored,
    //    then batchSize / P rows from each, uniform over that patient's transitions; rows
    //    are grouped by patient, in the order the patients were drawn.
    //  - twinGoalShare: the share of rows whose positive goal is the twin image of o_T
    //    (cross-patient goals; needs ReplayConfig::twinImages when > 0). At 0 no random
    //    draw is made for it, so batches are those of a buffer without twins.
    // Throws teesim::Error for batchSize < 1, gamma outside [0, 1), batchSize not divisible
    // by P, fewer than P patients stored, a twin share outside [0, 1] or without twin images,
    // or an empty buffer. Same buffer contents and same rng state give the same batch.
    ReplayBatch sample(int batchSize, int patientsPerBatch, double gamma, Rng& rng, double twinGoalShare = 0.0) const;

    // Binary checkpoint of the config, the id counter and every stored trajectory (open
    // trajectories are not saved: actors restart their episodes on resume). Holds the lock
    // while writing. Little-endian, native float layout.
    void save(std::ostream& out) const;
    // Throws teesim::Error on a wrong magic or version, invalid contents, or a truncated stream.
    static ReplayBuffer load(std::istream& in);

private:
    struct Open;
    struct Trajectory {
        uint64_t id = 0;
        int patient = 0;
        size_t start = 0;             // first ring slot
        int length = 0;               // steps
        uint64_t cumBefore = 0;       // global transition counter before this trajectory
        std::vector<uint8_t> goalImage;
        float goalPose[kPoseDim]{};
    };
    struct PatientEntry {
        uint64_t seq;                 // commit sequence number of the trajectory
        uint64_t cumBefore;           // this patient's transition counter before it
    };
    struct PatientTrajectories {
        std::deque<PatientEntry> entries;
        uint64_t cumEnd = 0;
    };
    struct Block {
        std::vector<uint8_t> images;  // [blockSteps, S, S]
        std::vector<float> actions;   // [blockSteps, 5]
        std::vector<float> poses;     // [blockSteps, 12]
        std::vector<uint8_t> twins;   // [blockSteps, S, S] with ReplayConfig::twinImages
        std::vector<float> experts;   // [blockSteps, 5] with ReplayConfig::expertLabels
    };

    size_t pixels() const { return size_t(m_config.observationSize) * size_t(m_config.observationSize); }
    // Ring slot storage, allocated block by block on first write.
    Block& blockForWrite(size_t slot);
    const uint8_t* imageAt(size_t slot) const;
    const float* actionAt(size_t slot) const;
    const float* poseAt(size_t slot) const;
    const uint8_t* twinAt(size_t slot) const;
    const float* expertAt(size_t slot) const;
    float* expertForWrite(size_t slot);
    uint8_t* twinForWrite(size_t slot);
    uint8_t* imageForWrite(size_t slot);
    float* actionForWrite(size_t slot);
    float* poseForWrite(size_t slot);

    // All below: m_mutex held.
    // Reserves `length` contiguous ring slots (evicting), registers the trajectory and
    // returns it; the caller fills the slots.
    Trajectory& commitLocked(uint64_t id, int patient, int length, std::vector<uint8_t> goalImage,
                             const float goalPose[kPoseDim]);
    void evictOldestLocked();
    const Trajectory& trajectoryBySeqLocked(uint64_t seq) const;
    const Trajectory* findLocked(uint64_t id) const;
    void fillRowLocked(ReplayBatch& batch, int row, const Trajectory& traj, int t, double gamma, double twinGoalShare,
                       Rng& rng) const;

    ReplayConfig m_config;
    size_t m_blockSteps = 1;
    mutable std::mutex m_mutex;

    std::vector<std::unique_ptr<Block>> m_blocks;
    size_t m_head = 0;                        // next free ring slot
    size_t m_used = 0;                        // occupied slots
    std::deque<Trajectory> m_trajectories;    // stored, in commit (= FIFO eviction) order
    uint64_t m_frontSeq = 0;                  // commit sequence number of m_trajectories.front()
    uint64_t m_cumEnd = 0;                    // global transition counter
    std::map<int, PatientTrajectories> m_patients;  // only patients with stored trajectories
    uint64_t m_nextId = 1;
    std::unordered_map<uint64_t, std::unique_ptr<Open>> m_open;
    std::vector<std::unique_ptr<Open>> m_spareOpen;  // recycled staging buffers
};

} // namespace teesim::rl
