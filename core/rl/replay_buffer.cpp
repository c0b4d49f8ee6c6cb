#include "rl/replay_buffer.h"

#include "common/error.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <istream>
#include <ostream>
#include <string>
#include <unordered_set>

#include <zlib.h>

namespace teesim::rl {

namespace {

static_assert(std::endian::native == std::endian::little, "replay checkpoints are written little-endian");

constexpr char kMagic[8] = {'T', 'E', 'E', 'R', 'P', 'L', 'A', 'Y'};
// 1: no checksum (still read, with a warning); 2: a CRC-32 of everything before it ends the file;
// 3: a twin-image flag after the capacity, and with it a twin image after each step's image;
// 4: an expert-label flag after it, and with it the expert's action after each step's pose.
constexpr uint32_t kFormatVersion = 4;
constexpr uint32_t kFirstTwinVersion = 3;
constexpr uint32_t kFirstExpertVersion = 4;
constexpr uint32_t kFirstChecksummedVersion = 2;
// Ring blocks of about this many bytes of images: large contiguous allocations, made only
// when the ring first reaches them, so a big capacity costs nothing until it fills.
constexpr size_t kBlockImageBytes = size_t(8) << 20;
// 134M steps (550 GB of 64x64 images): beyond any machine, and it bounds the ring's block
// table, allocated up front (75 MB at most, at 256x256), whatever a replay file declares.
constexpr size_t kMaxCapacitySteps = size_t(1) << 27;

// Reads the stream, keeping a CRC-32 of everything read.
class Reader {
public:
    explicit Reader(std::istream& in) : m_in(in) {}
    void bytes(void* p, size_t n) {
        m_in.read(static_cast<char*>(p), std::streamsize(n));
        if (!m_in || size_t(m_in.gcount()) != n) throw Error("replay checkpoint: truncated stream");
        m_crc = uint32_t(crc32(m_crc, static_cast<const Bytef*>(p), uInt(n)));
    }
    template <class T>
    T get() {
        T v;
        bytes(&v, sizeof v);
        return v;
    }
    uint32_t crc() const { return m_crc; }
    bool atEnd() { return m_in.peek() == std::char_traits<char>::eof(); }

private:
    std::istream& m_in;
    uint32_t m_crc = uint32_t(crc32(0L, Z_NULL, 0));
};

// Writes to the stream, keeping a CRC-32 of everything written.
class Writer {
public:
    explicit Writer(std::ostream& out) : m_out(out) {}
    void bytes(const void* p, size_t n) {
        m_out.write(static_cast<const char*>(p), std::streamsize(n));
        m_crc = uint32_t(crc32(m_crc, static_cast<const Bytef*>(p), uInt(n)));
    }
    template <class T>
    void put(const T& v) {
        bytes(&v, sizeof v);
    }
    uint32_t crc() const { return m_crc; }

private:
    std::ostream& m_out;
    uint32_t m_crc = uint32_t(crc32(0L, Z_NULL, 0));
};

template <class T>
void put(std::ostream& out, const T& v) {
    out.write(reinterpret_cast<const char*>(&v), sizeof v);
}

void checkAction(const float action[kActionDim], const char* what = "action") {
    for (int d = 0; d < kActionDim; ++d)
        if (!(action[d] >= -1.0f && action[d] <= 1.0f))
            throw Error(std::string("ReplayBuffer::addStep: ") + what + "[" + std::to_string(d) + "] = " +
                        std::to_string(action[d]) + " is outside [-1, 1]");
}

// A flag byte of a replay checkpoint's header (0 or 1).
bool readFlag(uint8_t v, const char* what) {
    if (v > 1) throw Error(std::string("replay checkpoint: bad ") + what + " flag");
    return v == 1;
}

} // namespace

// A trajectory an actor is still writing; never visible to sample().
struct ReplayBuffer::Open {
    int patient = 0;
    int length = 0;
    std::vector<uint8_t> goalImage;
    float goalPose[kPoseDim]{};
    std::vector<uint8_t> images;  // [length, S, S]
    std::vector<float> actions;   // [length, 5]
    std::vector<float> poses;     // [length, 12]
    std::vector<uint8_t> twins;   // [length, S, S] with twin images
    std::vector<float> experts;   // [length, 5] with expert labels
};

void ReplayConfig::validate() const {
    if (observationSize < 1 || observationSize > 4096)
        throw Error("ReplayConfig: field 'observationSize' must be in 1..4096");
    if (capacitySteps < 2 || capacitySteps > kMaxCapacitySteps)
        throw Error("ReplayConfig: field 'capacitySteps' must be in 2..2^27");
}

ReplayBuffer::ReplayBuffer(ReplayConfig config) : m_config(config) {
    m_config.validate();
    m_blockSteps = std::clamp<size_t>(kBlockImageBytes / pixels(), 1, m_config.capacitySteps);
    m_blocks.resize((m_config.capacitySteps + m_blockSteps - 1) / m_blockSteps);
}

ReplayBuffer::ReplayBuffer(ReplayBuffer&& o) noexcept
    : m_config(o.m_config), m_blockSteps(o.m_blockSteps), m_blocks(std::move(o.m_blocks)), m_head(o.m_head),
      m_used(o.m_used), m_trajectories(std::move(o.m_trajectories)), m_frontSeq(o.m_frontSeq),
      m_cumEnd(o.m_cumEnd), m_patients(std::move(o.m_patients)), m_nextId(o.m_nextId), m_open(std::move(o.m_open)),
      m_spareOpen(std::move(o.m_spareOpen)) {}

ReplayBuffer& ReplayBuffer::operator=(ReplayBuffer&& o) noexcept {
    if (this == &o) return *this;
    m_config = o.m_config;
    m_blockSteps = o.m_blockSteps;
    m_blocks = std::move(o.m_blocks);
    m_head = o.m_head;
    m_used = o.m_used;
    m_trajectories = std::move(o.m_trajectories);
    m_frontSeq = o.m_frontSeq;
    m_cumEnd = o.m_cumEnd;
    m_patients = std::move(o.m_patients);
    m_nextId = o.m_nextId;
    m_open = std::move(o.m_open);
    m_spareOpen = std::move(o.m_spareOpen);
    return *this;
}

ReplayBuffer::~ReplayBuffer() = default;

// ---- ring storage -------------------------------------------------------------------------

ReplayBuffer::Block& ReplayBuffer::blockForWrite(size_t slot) {
    TEE_CHECK_LT(slot, m_config.capacitySteps);
    const size_t index = slot / m_blockSteps;
    auto& b = m_blocks[index];
    if (!b) {
        const size_t steps = std::min(m_blockSteps, m_config.capacitySteps - index * m_blockSteps);  // last one may be short
        b = std::make_unique<Block>();
        b->images.resize(steps * pixels());
        b->actions.resize(steps * kActionDim);
        b->poses.resize(steps * kPoseDim);
        if (m_config.twinImages) b->twins.resize(steps * pixels());
        if (m_config.expertLabels) b->experts.resize(steps * kActionDim);
    }
    return *b;
}

const uint8_t* ReplayBuffer::imageAt(size_t slot) const {
    return m_blocks[slot / m_blockSteps]->images.data() + (slot % m_blockSteps) * pixels();
}
const float* ReplayBuffer::actionAt(size_t slot) const {
    return m_blocks[slot / m_blockSteps]->actions.data() + (slot % m_blockSteps) * kActionDim;
}
const float* ReplayBuffer::poseAt(size_t slot) const {
    return m_blocks[slot / m_blockSteps]->poses.data() + (slot % m_blockSteps) * kPoseDim;
}
const uint8_t* ReplayBuffer::twinAt(size_t slot) const {
    return m_blocks[slot / m_blockSteps]->twins.data() + (slot % m_blockSteps) * pixels();
}
const float* ReplayBuffer::expertAt(size_t slot) const {
    return m_blocks[slot / m_blockSteps]->experts.data() + (slot % m_blockSteps) * kActionDim;
}
float* ReplayBuffer::expertForWrite(size_t slot) {
    return blockForWrite(slot).experts.data() + (slot % m_blockSteps) * kActionDim;
}
uint8_t* ReplayBuffer::twinForWrite(size_t slot) {
    return blockForWrite(slot).twins.data() + (slot % m_blockSteps) * pixels();
}
uint8_t* ReplayBuffer::imageForWrite(size_t slot) {
    return blockForWrite(slot).images.data() + (slot % m_blockSteps) * pixels();
}
float* ReplayBuffer::actionForWrite(size_t slot) {
    return blockForWrite(slot).actions.data() + (slot % m_blockSteps) * kActionDim;
}
float* ReplayBuffer::poseForWrite(size_t slot) {
    return blockForWrite(slot).poses.data() + (slot % m_blockSteps) * kPoseDim;
}

// ---- writing ------------------------------------------------------------------------------

uint64_t ReplayBuffer::beginTrajectory(int patient, const uint8_t* goalImage, const float goalPose[kPoseDim]) {
    if (!goalImage || !goalPose) throw Error("ReplayBuffer::beginTrajectory: null goal image or pose");
    std::unique_ptr<Open> open;
    {
        std::lock_guard lock(m_mutex);
        if (!m_spareOpen.empty()) {
            open = std::move(m_spareOpen.back());
            m_spareOpen.pop_back();
        }
    }
    if (!open) open = std::make_unique<Open>();
    open->patient = patient;
    open->length = 0;
    open->goalImage.assign(goalImage, goalImage + pixels());
    std::copy(goalPose, goalPose + kPoseDim, open->goalPose);
    open->images.clear();
    open->actions.clear();
    open->poses.clear();
    open->twins.clear();
    open->experts.clear();

    std::lock_guard lock(m_mutex);
    const uint64_t id = m_nextId++;
    m_open.emplace(id, std::move(open));
    return id;
}

void ReplayBuffer::addStep(uint64_t trajectory, const uint8_t* image, const float action[kActionDim],
                           const float pose[kPoseDim], const uint8_t* twinImage, const float* expertAction) {
    if (!image || !action || !pose) throw Error("ReplayBuffer::addStep: null image, action or pose");
    if (m_config.twinImages != (twinImage != nullptr))
        throw Error(m_config.twinImages ? "ReplayBuffer::addStep: this buffer stores twin images and none was given"
                                        : "ReplayBuffer::addStep: a twin image was given to a buffer without twin images");
    if (m_config.expertLabels != (expertAction != nullptr))
        throw Error(m_config.expertLabels ? "ReplayBuffer::addStep: this buffer stores expert labels and none was given"
                                          : "ReplayBuffer::addStep: an expert label was given to a buffer without expert labels");
    checkAction(action);
    if (expertAction) checkAction(expertAction, "expert action");
    std::lock_guard lock(m_mutex);
    auto it = m_open.find(trajectory);
    if (it == m_open.end())
        throw Error("ReplayBuffer::addStep: trajectory " + std::to_string(trajectory) + " is not open");
    Open& o = *it->second;
    if (size_t(o.length) >= m_config.capacitySteps)
        throw Error("ReplayBuffer::addStep: trajectory " + std::to_string(trajectory) +
                    " is longer than ReplayConfig 'capacitySteps' (" + std::to_string(m_config.capacitySteps) + ")");
    o.images.insert(o.images.end(), image, image + pixels());
    o.actions.insert(o.actions.end(), action, action + kActionDim);
    o.poses.insert(o.poses.end(), pose, pose + kPoseDim);
    if (twinImage) o.twins.insert(o.twins.end(), twinImage, twinImage + pixels());
    if (expertAction) o.experts.insert(o.experts.end(), expertAction, expertAction + kActionDim);
    ++o.length;
}

void ReplayBuffer::endTrajectory(uint64_t trajectory) {
    std::lock_guard lock(m_mutex);
    auto it = m_open.find(trajectory);
    if (it == m_open.end())
        throw Error("ReplayBuffer::endTrajectory: trajectory " + std::to_string(trajectory) + " is not open");
    std::unique_ptr<Open> o = std::move(it->second);
    m_open.erase(it);
    if (o->length >= 2) {
        Trajectory& tr = commitLocked(trajectory, o->patient, o->length, std::move(o->goalImage), o->goalPose);
        const size_t px = pixels();
        for (int i = 0; i < o->length; ++i) {
            const size_t slot = (tr.start + size_t(i)) % m_config.capacitySteps;
            std::memcpy(imageForWrite(slot), o->images.data() + size_t(i) * px, px);
            std::memcpy(actionForWrite(slot), o->actions.data() + size_t(i) * kActionDim, sizeof(float) * kActionDim);
            std::memcpy(poseForWrite(slot), o->poses.data() + size_t(i) * kPoseDim, sizeof(float) * kPoseDim);
            if (m_config.twinImages) std::memcpy(twinForWrite(slot), o->twins.data() + size_t(i) * px, px);
            if (m_config.expertLabels)
                std::memcpy(expertForWrite(slot), o->experts.data() + size_t(i) * kActionDim, sizeof(float) * kActionDim);
        }
    }
    // Recycle the staging buffers so that steady-state actors stop allocating.
    if (m_spareOpen.size() < 64) m_spareOpen.push_back(std::move(o));
}

ReplayBuffer::Trajectory& ReplayBuffer::commitLocked(uint64_t id, int patient, int length,
                                                     std::vector<uint8_t> goalImage,
                                                     const float goalPose[kPoseDim]) {
    TEE_CHECK_GE(length, 2);
    TEE_CHECK_LE(size_t(length), m_config.capacitySteps);
    while (m_config.capacitySteps - m_used < size_t(length)) evictOldestLocked();

    Trajectory tr;
    tr.id = id;
    tr.patient = patient;
    tr.start = m_head;
    tr.length = length;
    tr.cumBefore = m_cumEnd;
    tr.goalImage = std::move(goalImage);
    std::copy(goalPose, goalPose + kPoseDim, tr.goalPose);
    m_head = (m_head + size_t(length)) % m_config.capacitySteps;
    m_used += size_t(length);
    m_cumEnd += uint64_t(length - 1);  // transitions with a future step: t = 0 .. length-2

    const uint64_t seq = m_frontSeq + m_trajectories.size();
    PatientTrajectories& p = m_patients[patient];
    p.entries.push_back({seq, p.cumEnd});
    p.cumEnd += uint64_t(length - 1);
    m_trajectories.push_back(std::move(tr));
    return m_trajectories.back();
}

void ReplayBuffer::evictOldestLocked() {
    TEE_CHECK(!m_trajectories.empty());
    const Trajectory& tr = m_trajectories.front();
    // Trajectories occupy consecutive circular runs in commit order, so the oldest one
    // starts at the ring's tail.
    TEE_CHECK_EQ(tr.start, (m_head + m_config.capacitySteps - m_used) % m_config.capacitySteps);
    auto it = m_patients.find(tr.patient);
    TEE_CHECK(it != m_patients.end());
    TEE_CHECK_EQ(it->second.entries.front().seq, m_frontSeq);
    it->second.entries.pop_front();
    if (it->second.entries.empty()) m_patients.erase(it);
    m_used -= size_t(tr.length);
    m_trajectories.pop_front();
    ++m_frontSeq;
}

// ---- queries ------------------------------------------------------------------------------

size_t ReplayBuffer::size() const {
    std::lock_guard lock(m_mutex);
    return m_used;
}
size_t ReplayBuffer::trajectoryCount() const {
    std::lock_guard lock(m_mutex);
    return m_trajectories.size();
}
size_t ReplayBuffer::patientCount() const {
    std::lock_guard lock(m_mutex);
    return m_patients.size();
}
size_t ReplayBuffer::openTrajectoryCount() const {
    std::lock_guard lock(m_mutex);
    return m_open.size();
}

const ReplayBuffer::Trajectory* ReplayBuffer::findLocked(uint64_t id) const {
    // Commit order is not id order (actors finish out of order); a linear scan is fine for
    // this rarely used look-up.
    for (const auto& tr : m_trajectories)
        if (tr.id == id) return &tr;
    return nullptr;
}

bool ReplayBuffer::trajectoryGoal(uint64_t trajectory, uint8_t* goalImage, float goalPose[kPoseDim]) const {
    std::lock_guard lock(m_mutex);
    const Trajectory* tr = findLocked(trajectory);
    if (!tr) return false;
    if (goalImage) std::memcpy(goalImage, tr->goalImage.data(), pixels());
    if (goalPose) std::copy(tr->goalPose, tr->goalPose + kPoseDim, goalPose);
    return true;
}

const ReplayBuffer::Trajectory& ReplayBuffer::trajectoryBySeqLocked(uint64_t seq) const {
    TEE_CHECK_GE(seq, m_frontSeq);
    TEE_CHECK_LT(seq - m_frontSeq, uint64_t(m_trajectories.size()));
    return m_trajectories[size_t(seq - m_frontSeq)];
}

// ---- sampling -----------------------------------------------------------------------------

void ReplayBuffer::fillRowLocked(ReplayBatch& b, int row, const Trajectory& tr, int t, double gamma, double twinGoalShare,
                                 Rng& rng) const {
    const int last = tr.length - 1;
    TEE_CHECK(t >= 0 && t < last);
    // k ~ Geometric(1 - gamma) on {1, 2, ...} by inversion: with u uniform in (0, 1],
    // P(floor(log u / log gamma) >= j) = P(u <= gamma^j) = gamma^j.
    int k = 1;
    if (gamma > 0.0) {
        const double u = 1.0 - rng.uniform();  // (0, 1]: log(u) is finite
        const double kd = std::floor(std::log(u) / std::log(gamma)) + 1.0;
        k = kd >= double(last - t) ? last - t : int(kd);
    }
    const int T = t + k;

    const size_t cap = m_config.capacitySteps, px = pixels(), r = size_t(row);
    const size_t slotT = (tr.start + size_t(t)) % cap;
    const size_t slotNext = (tr.start + size_t(t) + 1) % cap;
    const size_t slotGoal = (tr.start + size_t(T)) % cap;
    std::memcpy(b.observations.data() + r * px, imageAt(slotT), px);
    const bool twin = twinGoalShare > 0 && rng.uniform() < twinGoalShare;
    std::memcpy(b.goals.data() + r * px, twin ? twinAt(slotGoal) : imageAt(slotGoal), px);
    b.twinGoal[r] = twin;
    std::memcpy(b.actions.data() + r * kActionDim, actionAt(slotT), sizeof(float) * kActionDim);
    std::memcpy(b.poses.data() + r * kPoseDim, poseAt(slotT), sizeof(float) * kPoseDim);
    std::memcpy(b.nextPoses.data() + r * kPoseDim, poseAt(slotNext), sizeof(float) * kPoseDim);
    std::memcpy(b.goalPoses.data() + r * kPoseDim, tr.goalPose, sizeof(float) * kPoseDim);
    if (m_config.expertLabels) {
        std::memcpy(b.commandGoals.data() + r * px, tr.goalImage.data(), px);
        std::memcpy(b.expertActions.data() + r * kActionDim, expertAt(slotT), sizeof(float) * kActionDim);
    }
    b.patient[r] = tr.patient;
    b.trajectory[r] = tr.id;
    b.t[r] = t;
    b.T[r] = T;
}

ReplayBatch ReplayBuffer::sample(int batchSize, int patientsPerBatch, double gamma, Rng& rng, double twinGoalShare) const {
    if (batchSize < 1) throw Error("ReplayBuffer::sample: batch size must be >= 1, got " + std::to_string(batchSize));
    if (patientsPerBatch < 0)
        throw Error("ReplayBuffer::sample: patients per batch must be >= 0, got " + std::to_string(patientsPerBatch));
    if (!(gamma >= 0.0 && gamma < 1.0))
        throw Error("ReplayBuffer::sample: gamma must be in [0, 1), got " + std::to_string(gamma));
    if (patientsPerBatch > 0 && batchSize % patientsPerBatch != 0)
        throw Error("ReplayBuffer::sample: batch size " + std::to_string(batchSize) +
                    " is not divisible by patients per batch " + std::to_string(patientsPerBatch));
    if (!(twinGoalShare >= 0.0 && twinGoalShare <= 1.0))
        throw Error("ReplayBuffer::sample: twin goal share must be in [0, 1], got " + std::to_string(twinGoalShare));
    if (twinGoalShare > 0 && !m_config.twinImages)
        throw Error("ReplayBuffer::sample: twin goals requested from a buffer without twin images");

    // Allocate outside the lock.
    ReplayBatch b;
    const size_t n = size_t(batchSize), px = pixels();
    b.size = batchSize;
    b.imageSide = m_config.observationSize;
    b.observations.resize(n * px);
    b.goals.resize(n * px);
    b.actions.resize(n * kActionDim);
    b.poses.resize(n * kPoseDim);
    b.nextPoses.resize(n * kPoseDim);
    b.goalPoses.resize(n * kPoseDim);
    b.patient.resize(n);
    b.trajectory.resize(n);
    b.t.resize(n);
    b.T.resize(n);
    b.twinGoal.assign(n, 0);
    if (m_config.expertLabels) {
        b.commandGoals.resize(n * px);
        b.expertActions.resize(n * kActionDim);
    }

    std::lock_guard lock(m_mutex);
    if (m_trajectories.empty()) throw Error("ReplayBuffer::sample: the buffer holds no ended trajectories");

    if (patientsPerBatch == 0) {
        const uint64_t base = m_trajectories.front().cumBefore;
        const uint64_t total = m_cumEnd - base;
        for (int row = 0; row < batchSize; ++row) {
            const uint64_t u = base + rng.below(total);
            auto it = std::upper_bound(m_trajectories.begin(), m_trajectories.end(), u,
                                       [](uint64_t v, const Trajectory& tr) { return v < tr.cumBefore; });
            --it;
            fillRowLocked(b, row, *it, int(u - it->cumBefore), gamma, twinGoalShare, rng);
        }
        return b;
    }

    if (m_patients.size() < size_t(patientsPerBatch))
        throw Error("ReplayBuffer::sample: " + std::to_string(patientsPerBatch) + " patients per batch requested but only " +
                    std::to_string(m_patients.size()) + " patients are stored");
    // P distinct patients by a partial Fisher-Yates shuffle of the (sorted, hence
    // deterministic) patient list.
    std::vector<const PatientTrajectories*> patients;
    patients.reserve(m_patients.size());
    for (const auto& [id, p] : m_patients) patients.push_back(&p);
    const int perPatient = batchSize / patientsPerBatch;
    int row = 0;
    for (int i = 0; i < patientsPerBatch; ++i) {
        const size_t j = size_t(i) + size_t(rng.below(patients.size() - size_t(i)));
        std::swap(patients[size_t(i)], patients[j]);
        const PatientTrajectories& p = *patients[size_t(i)];
        const uint64_t base = p.entries.front().cumBefore;
        const uint64_t total = p.cumEnd - base;
        for (int r = 0; r < perPatient; ++r, ++row) {
            const uint64_t u = base + rng.below(total);
            auto it = std::upper_bound(p.entries.begin(), p.entries.end(), u,
                                       [](uint64_t v, const PatientEntry& e) { return v < e.cumBefore; });
            --it;
            fillRowLocked(b, row, trajectoryBySeqLocked(it->seq), int(u - it->cumBefore), gamma, twinGoalShare, rng);
        }
    }
    return b;
}

// ---- checkpoints --------------------------------------------------------------------------
// Layout: magic[8] | u32 version | i32 observationSize | u64 capacitySteps | u8 twinImages
// (version 3 on) | u8 expertLabels (version 4 on) | u64 nextId | u64 trajectoryCount | per
// trajectory (oldest first): u64 id, i32 patient, i32 length, f32 goalPose[12], u8
// goalImage[S*S], then per step: u8 image[S*S], u8 twin[S*S] (with twin images), f32 action[5],
// f32 pose[12], f32 expert[5] (with expert labels) | u32 CRC-32 (version 2 on).

void ReplayBuffer::save(std::ostream& out) const {
    std::lock_guard lock(m_mutex);
    const size_t px = pixels();
    Writer w(out);
    w.bytes(kMagic, sizeof kMagic);
    w.put(kFormatVersion);
    w.put(int32_t(m_config.observationSize));
    w.put(uint64_t(m_config.capacitySteps));
    w.put(uint8_t(m_config.twinImages));
    w.put(uint8_t(m_config.expertLabels));
    w.put(uint64_t(m_nextId));
    w.put(uint64_t(m_trajectories.size()));
    for (const Trajectory& tr : m_trajectories) {
        w.put(uint64_t(tr.id));
        w.put(int32_t(tr.patient));
        w.put(int32_t(tr.length));
        w.bytes(tr.goalPose, sizeof tr.goalPose);
        w.bytes(tr.goalImage.data(), px);
        for (int i = 0; i < tr.length; ++i) {
            const size_t slot = (tr.start + size_t(i)) % m_config.capacitySteps;
            w.bytes(imageAt(slot), px);
            if (m_config.twinImages) w.bytes(twinAt(slot), px);
            w.bytes(actionAt(slot), sizeof(float) * kActionDim);
            w.bytes(poseAt(slot), sizeof(float) * kPoseDim);
            if (m_config.expertLabels) w.bytes(expertAt(slot), sizeof(float) * kActionDim);
        }
    }
    const uint32_t crc = w.crc();
    put(out, crc);
    if (!out) throw Error("replay checkpoint: write failed");
}

ReplayBuffer ReplayBuffer::load(std::istream& in) {
    Reader r(in);
    char magic[sizeof kMagic];
    r.bytes(magic, sizeof magic);
    if (std::memcmp(magic, kMagic, sizeof kMagic) != 0) throw Error("replay checkpoint: not a replay buffer (bad magic)");
    const uint32_t version = r.get<uint32_t>();
    if (version < 1 || version > kFormatVersion)
        throw Error("replay checkpoint: format version " + std::to_string(version) + " is not supported (1 to " +
                    std::to_string(kFormatVersion) + ")");
    ReplayConfig cfg;
    cfg.observationSize = r.get<int32_t>();
    const uint64_t capacity = r.get<uint64_t>();
    if (capacity > kMaxCapacitySteps) throw Error("replay checkpoint: capacitySteps out of range");
    cfg.capacitySteps = size_t(capacity);
    if (version >= kFirstTwinVersion) cfg.twinImages = readFlag(r.get<uint8_t>(), "twin-image");
    if (version >= kFirstExpertVersion) cfg.expertLabels = readFlag(r.get<uint8_t>(), "expert-label");
    try {
        cfg.validate();
    } catch (const Error& e) {
        throw Error(std::string("replay checkpoint: ") + e.what());
    }
    const uint64_t nextId = r.get<uint64_t>();
    const uint64_t count = r.get<uint64_t>();
    if (nextId < 1) throw Error("replay checkpoint: bad trajectory id counter");
    if (count > cfg.capacitySteps / 2) throw Error("replay checkpoint: more trajectories than the capacity holds");

    ReplayBuffer buf(cfg);
    buf.m_nextId = nextId;
    const size_t px = buf.pixels();
    std::unordered_set<uint64_t> ids;
    std::vector<uint8_t> goalImage;
    float goalPose[kPoseDim];
    for (uint64_t i = 0; i < count; ++i) {
        const uint64_t id = r.get<uint64_t>();
        const int32_t patient = r.get<int32_t>();
        const int32_t length = r.get<int32_t>();
        if (id == 0 || id >= nextId || !ids.insert(id).second) throw Error("replay checkpoint: bad trajectory id");
        if (length < 2 || uint64_t(length) > cfg.capacitySteps - buf.m_used)
            throw Error("replay checkpoint: bad trajectory length " + std::to_string(length));
        r.bytes(goalPose, sizeof goalPose);
        goalImage.resize(px);
        r.bytes(goalImage.data(), px);
        // The stored trajectories fit the capacity (checked above), so nothing is evicted
        // and the ring is filled from slot 0 in the saved order.
        Trajectory& tr = buf.commitLocked(id, patient, length, std::move(goalImage), goalPose);
        for (int s = 0; s < length; ++s) {
            const size_t slot = (tr.start + size_t(s)) % cfg.capacitySteps;
            r.bytes(buf.imageForWrite(slot), px);
            if (cfg.twinImages) r.bytes(buf.twinForWrite(slot), px);
            r.bytes(buf.actionForWrite(slot), sizeof(float) * kActionDim);
            r.bytes(buf.poseForWrite(slot), sizeof(float) * kPoseDim);
            if (cfg.expertLabels) r.bytes(buf.expertForWrite(slot), sizeof(float) * kActionDim);
        }
        goalImage = {};
    }
    if (version >= kFirstChecksummedVersion) {
        const uint32_t computed = r.crc();
        uint32_t stored = 0;
        try {
            stored = r.get<uint32_t>();
        } catch (const Error&) {
            throw Error("replay checkpoint: truncated stream (no checksum)");
        }
        if (stored != computed) throw Error("replay checkpoint: checksum mismatch (the file is corrupted)");
    } else {
        std::fprintf(stderr, "warning: replay checkpoint of format 1 has no checksum; it is read unverified\n");
    }
    if (!r.atEnd()) throw Error("replay checkpoint: trailing bytes after the end of the buffer");
    return buf;
}

} // namespace teesim::rl
