#pragma once
// Goals of one's own, beside the library's views: bookmarks saved in the trainer (the image
// and the probe pose on a patient, which the policy guides back to, as in ICE view
// recovery) and goal images from files (another patient's frame, a screenshot from a real
// machine), which have no ground-truth pose. Stored as JSON (format "tee-goals", version
// kGoalsFormatVersion) with each goal's image as a PNG beside the file:
//
//   {"format": "tee-goals", "version": 1, "goals": [
//     {"name": "LAA from the trainee's angle", "cohort": "default", "patient": "P0790",
//      "pose": [35.2, 10.0, 60.0, 5.0, 0.0], "image": "goal-1.png", "created": "2026-12-15T18:00:00Z"},
//     {"name": "Screenshot", "image": "goal-2.png", "source": "/home/me/shot.png", ...}]}
//
// "pose" (advance mm, rotation, omniplane, anteflexion, lateral flexion in degrees) is the
// ground truth on "patient"; a goal without it is image-only. An optional "view" (a library
// view id, with a pose) marks a bookmark at that view: `tee-cli goals` writes them, and eval
// tables such goals per view.

#include "common/json_util.h"
#include "probe/probe_state.h"

#include <opencv2/core.hpp>

#include <optional>
#include <string>
#include <vector>

namespace teesim::curriculum {

inline constexpr const char* kGoalsFormat = "tee-goals";
inline constexpr int kGoalsFormatVersion = 1;
// A goal image must be at least this many pixels on its shorter side, and not blank: the
// standard deviation of its grey levels at least kMinGoalImageStdGrey.
inline constexpr int kMinGoalImagePx = 32;
inline constexpr double kMinGoalImageStdGrey = 2.0;
inline constexpr size_t kMaxGoalNameChars = 80;
// The side of the square image a bookmark stores (the trainer's "Save as goal" and
// `tee-cli goals`), larger than any observation so a goal can serve every model.
inline constexpr int kBookmarkImagePx = 256;

struct CustomGoal {
    std::string name;                      // unique in its file
    std::string cohort = "default";        // the patient's cohort (pose goals)
    std::string patient;                   // the patient the pose is on ("" for an image-only goal)
    std::optional<probe::ProbeState> pose; // the ground truth; none: image only ("no ground-truth pose")
    std::string view;                      // the library view id a protocol goal bookmarks (tee-cli goals; needs a pose), else ""
    std::string image;                     // PNG file name, relative to the goals file's folder
    std::string source;                    // where an image-only goal's image came from
    std::string created;                   // ISO 8601 UTC
    bool hasPose() const { return pose.has_value(); }
};

struct CustomGoals {
    std::vector<CustomGoal> goals;
    std::string path;  // the file they were read from / are written to

    // The goals on a patient (pose goals), and every image-only goal.
    std::vector<const CustomGoal*> forPatient(const std::string& cohort, const std::string& patient) const;
    const CustomGoal* find(const std::string& name) const;  // null when absent
    // The folder images are relative to.
    std::string folder() const;
    std::string imagePath(const CustomGoal& g) const;
};

// Reads and validates (format, version, every field, unique names, images that exist).
// A missing file is no goals. Throws teesim::Error "<path>: goal N 'name': field 'f' ...".
CustomGoals loadCustomGoals(const std::string& path);
// Parses without touching image files (fuzzing, tests).
CustomGoals parseCustomGoals(const Json& j, const std::string& source);
Json customGoalsToJson(const CustomGoals& goals);

// Adds a goal whose image (any size, CV_8UC1) is written as a PNG beside the file, then the
// file; both atomic. A name already taken is refused (teesim::Error), nothing written.
// Returns the stored goal.
CustomGoal addCustomGoal(CustomGoals& goals, CustomGoal goal, const cv::Mat& image);
// Adds many goals (images[i] is goals[i]'s) with one write of the file: every name and image
// is checked first, then the images are written, then the file. On any failure nothing is
// added, the file is as it was and the images written so far are removed.
std::vector<CustomGoal> addCustomGoals(CustomGoals& goals, std::vector<CustomGoal> added, const std::vector<cv::Mat>& images);

// Reads any image file as a goal image: grey, at least kMinGoalImagePx on its shorter side,
// not blank. Throws teesim::Error naming the file and the problem.
cv::Mat readGoalImage(const std::string& path);
// A goal image as an observation: the centred square crop resized to side x side (INTER_AREA).
cv::Mat goalObservation(const cv::Mat& image, int side);

} // namespace teesim::curriculum
