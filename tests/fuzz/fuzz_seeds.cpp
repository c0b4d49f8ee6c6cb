// Writes the seed corpus of every fuzz target, with the project's own writers, into
// DIR/<target>/ (nifti, landmarks, tissues, views, run_config, model, replay, class_map, dicom,
// curriculum, progress_db, goals, goal_image).
//   fuzz-seeds DIR
#include "common/time_stamp.h"
#include "dicom_writer.h"
#include "anatomy/nifti_io.h"
#include "anatomy/phantom_generator.h"
#include "common/atomic_file.h"
#include "common/error.h"
#include "common/resources.h"
#include "rl/agent.h"
#include "rl/agent_config.h"
#include "rl/replay_buffer.h"
#include "rl/trainer.h"
#include "progress/progress_db.h"
#include "curriculum/curriculum.h"
#include "curriculum/custom_goals.h"
#include "probe/probe_state.h"

#include <opencv2/imgcodecs.hpp>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

using namespace teesim;
namespace fs = std::filesystem;

namespace {
void writeNifti(const fs::path& dir) {
    // A coarse phantom (4 mm voxels) as .nii and .nii.gz, its landmarks, and a tiny map with
    // anisotropic spacing.
    anatomy::PhantomConfig pc;
    pc.spacingMm = 4.0;
    const anatomy::Phantom ph = anatomy::PhantomGenerator(7, pc).generate();
    anatomy::writeNiftiLabels((dir / "nifti" / "phantom4mm.nii").string(), ph.volume);
    anatomy::writeNiftiLabels((dir / "nifti" / "phantom4mm.nii.gz").string(), ph.volume);
    anatomy::LabelVolume tiny(Vec3i(6, 5, 4), Vec3(0.8, 1.2, 2.5), Vec3(-3, 4, -5), 1);
    for (size_t i = 0; i < tiny.voxels.size(); ++i) tiny.voxels[i] = uint8_t(i % 23);
    anatomy::writeNiftiLabels((dir / "nifti" / "tiny.nii").string(), tiny);
    // What the importer tells apart: another tool's multilabel map (unmarked, IDs up to 117), a
    // CT (int16 HU, LPS) and a single LPS mask.
    anatomy::NiftiWriteOptions foreign;
    foreign.description = "";
    anatomy::LabelVolume ml = tiny;
    for (size_t i = 0; i < ml.voxels.size(); ++i) ml.voxels[i] = uint8_t((i * 37) % 118);
    anatomy::writeNiftiLabels((dir / "nifti" / "multilabel.nii").string(), ml, foreign);
    foreign.orientation = anatomy::NiftiOrientation::Lps;
    std::vector<int16_t> hu(tiny.voxelCount());
    for (size_t i = 0; i < hu.size(); ++i) hu[i] = int16_t(int(i * 97 % 2000) - 1000);
    anatomy::writeNiftiInt16((dir / "nifti" / "ct.nii").string(), tiny, hu, foreign);
    anatomy::LabelVolume mask = tiny;
    for (size_t i = 0; i < mask.voxels.size(); ++i) mask.voxels[i] = uint8_t(i % 3 == 0);
    anatomy::writeNiftiLabels((dir / "nifti" / "mask.nii").string(), mask, foreign);
    const std::string sidecarOf = (dir / "landmarks" / "phantom.nii").string();
    anatomy::writeLandmarkSidecar(sidecarOf, ph.landmarks);
}

// Slices of a tiny CT series, one file each (the target reads one slice per input).
void writeDicom(const fs::path& dir) {
    testing::DicomSeries d;
    d.rows = 6;
    d.columns = 5;
    d.slices = 2;
    d.rowSpacingMm = 0.9;
    d.columnSpacingMm = 0.7;
    d.stored = [](int c, int r, int s) { return int16_t(c + 10 * r + 100 * s); };
    const fs::path tmp = dir / "dicom" / "series";
    fs::create_directories(tmp);
    testing::writeDicomSeries(tmp.string(), d, {0, 1});
    for (const auto& e : fs::directory_iterator(tmp)) fs::rename(e.path(), dir / "dicom" / e.path().filename());
    fs::remove(tmp);
}

rl::AgentConfig tinyConfig(const std::string& preset) {
    rl::AgentConfig c = rl::AgentConfig::fromPreset(preset);
    c.batchSize = 16;
    c.encoderChannels = 4;
    c.featureDim = 8;
    c.hiddenDim = 8;
    if (preset.rfind("crl", 0) == 0) c.reprDim = 8;
    return c;
}

void writeModels(const fs::path& dir) {
    for (const std::string preset : {"crl-ba", "rl-tee", "sac"}) {
        auto agent = rl::makeAgent(tinyConfig(preset), "cpu", 1);
        const std::string base = (dir / "model" / preset).string();
        agent->saveModel(base + ".teemodel", Json{{"env_steps", 64}});
        agent->saveCheckpoint(base + "-checkpoint.teemodel", Json{{"env_steps", 64}});
    }
}

void writeReplay(const fs::path& dir) {
    rl::ReplayConfig rc;
    rc.observationSize = 32;
    rc.capacitySteps = 16;
    rl::ReplayBuffer buf(rc);
    std::vector<uint8_t> image(32 * 32);
    float pose[rl::kPoseDim] = {1, 2, 3, 1, 0, 0, 0, 1, 0, 0, 0, 1}, action[rl::kActionDim] = {0.5f, -0.5f, 0, 1, -1};
    for (int t = 0; t < 2; ++t) {
        for (size_t i = 0; i < image.size(); ++i) image[i] = uint8_t(i * (t + 3));
        const uint64_t id = buf.beginTrajectory(t, image.data(), pose);
        for (int s = 0; s < 3 + t; ++s) buf.addStep(id, image.data(), action, pose);
        buf.endTrajectory(id);
    }
    std::ostringstream out(std::ios::binary);
    buf.save(out);
    const std::string v2 = out.str();
    writeFileAtomic((dir / "replay" / "replay-2.bin").string(), v2);
    // Format 1: the same stream without its checksum.
    std::string v1 = v2.substr(0, v2.size() - 4);
    const uint32_t version = 1;
    std::memcpy(v1.data() + 8, &version, 4);
    writeFileAtomic((dir / "replay" / "replay-1.bin").string(), v1);
    std::ostringstream empty(std::ios::binary);
    rl::ReplayBuffer(rc).save(empty);
    writeFileAtomic((dir / "replay" / "empty.bin").string(), empty.str());
}

void writeRunConfigs(const fs::path& dir) {
    rl::TrainConfig c;
    writeFileAtomic((dir / "run_config" / "default.json").string(), c.toJson().dump(2));
    c.crl = tinyConfig("rl-tee");
    c.view = "me_4ch";
    c.env.crossViewGoalShare = 0.25;
    c.env.randomGoalShare = 0.125;
    c.env.randomStartShare = 0.5;
    writeFileAtomic((dir / "run_config" / "baseline-mixed.json").string(), c.toJson().dump());
}
} // namespace

// A small progress database: one trainee, a session, an attempt with a trajectory and one without.
void writeProgressDb(const fs::path& dir) {
    const std::string path = (dir / "progress_db" / "progress.sqlite").string();
    progress::ProgressDb db(path);
    const int64_t session = db.beginSession(db.addTrainee("Seed"), "basic-perioperative", "assessment");
    progress::AttemptRecord a;
    a.sessionId = session;
    a.curriculum = "basic-perioperative";
    a.taskId = a.goalView = "me_2ch";
    a.patient = "P006";
    a.mode = "assessment";
    a.started = utcTimestamp();
    a.timeLimitS = 180;
    a.score.metrics = {12.5, 30, 4, 2, 1.5};
    a.score.finalError = {3, 7};
    a.score.passed = true;
    a.score.verdict = "passed";
    for (int i = 0; i < 6; ++i) {
        curriculum::TrajectorySample s;
        s.tS = 0.5 * i;
        s.state = probe::ProbeState{100.0 + i, 0, 10.0 * i, 0, 0};
        s.tipMm = Vec3(1.0 * i, 0, 0);
        s.inputDof = i % 2 ? 0 : 2;
        if (i > 2) s.guidance = probe::DofVector{1, 0, 0, 0, 0};
        a.trajectory.push_back(s);
    }
    db.addAttempt(a);
    a.trajectory.clear();
    a.score.end = curriculum::AttemptEnd::TimedOut;
    db.addAttempt(a);
}

// A goals file with a pose goal and an image-only goal, and goal images as PNG, JPEG and BMP.
void writeGoals(const fs::path& dir) {
    cv::Mat img(48, 64, CV_8UC1);
    for (int y = 0; y < img.rows; ++y)
        for (int x = 0; x < img.cols; ++x) img.at<uint8_t>(y, x) = uint8_t((x * 7 + y * 13) % 256);
    curriculum::CustomGoals goals;
    goals.path = (dir / "goals" / "goals.json").string();
    curriculum::CustomGoal pose;
    pose.name = "bookmark";
    pose.patient = "P006";
    pose.pose = probe::ProbeState{40, 10, 30, 5, 0};
    curriculum::addCustomGoal(goals, pose, img);
    curriculum::CustomGoal shot;
    shot.name = "screenshot";
    shot.source = "/tmp/shot.png";
    curriculum::addCustomGoal(goals, shot, img);
    for (const char* ext : {".png", ".jpg", ".bmp"}) {
        std::vector<unsigned char> bytes;
        cv::imencode(ext, img, bytes);
        writeFileAtomic((dir / "goal_image" / (std::string("goal") + ext)).string(), bytes);
    }
}

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: fuzz-seeds DIR\n");
        return 2;
    }
    try {
        const fs::path dir = argv[1];
        for (const char* t : {"nifti", "landmarks", "tissues", "views", "run_config", "model", "replay", "class_map", "dicom",
                              "curriculum", "progress_db", "goals", "goal_image"}) {
            fs::remove_all(dir / t);  // only what this build writes
            fs::create_directories(dir / t);
        }
        writeNifti(dir);
        fs::copy_file(resourcePath("tissues.json"), dir / "tissues" / "tissues.json", fs::copy_options::overwrite_existing);
        fs::copy_file(resourcePath("views.json"), dir / "views" / "views.json", fs::copy_options::overwrite_existing);
        for (const char* m : {"total", "heartchambers_highres"})
            fs::copy_file(resourcePath(std::string("class_maps/") + m + ".json"), dir / "class_map" / (std::string(m) + ".json"),
                          fs::copy_options::overwrite_existing);
        writeFileAtomic((dir / "class_map" / "plain.json").string(), "{\"1\": \"heart\", \"2\": \"aorta\", \"7\": \"esophagus\"}");
        writeDicom(dir);
        for (const auto& e : fs::directory_iterator(curriculum::shippedCurriculaDir()))
            fs::copy_file(e.path(), dir / "curriculum" / e.path().filename(), fs::copy_options::overwrite_existing);
        writeProgressDb(dir);
        writeGoals(dir);
        writeRunConfigs(dir);
        writeModels(dir);
        writeReplay(dir);
        std::printf("fuzz-seeds: seed corpus written to %s\n", dir.string().c_str());
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "fuzz-seeds: %s\n", e.what());
        return 1;
    }
}
