#pragma once
// Curricula: ordered training tasks, each a goal view to find on a named patient, read from
// resources/curricula/*.json (format "tee-curriculum", version kCurriculumFormatVersion).
//
//   {"format": "tee-curriculum", "version": 1, "id": "basic-perioperative",
//    "title": "Basic perioperative exam", "description": "...", "cohort": "default",
//    "defaults": {"patient": "P0790", "guidance": true, "time_limit_s": 180},
//    "tasks": [{"id": "me_4ch", "goal_view": "me_4ch", "start": "neutral",
//               "pass": {"position_mm": 5, "angle_deg": 10}}, ...]}
//
// "defaults" holds any task field but "id"; a task's own fields override it. Every field is
// checked at load: an unknown field, view or patient is refused naming the file, the task
// and the field.

#include "common/json_util.h"
#include "probe/kinematics.h"

#include <string>
#include <vector>

namespace teesim::curriculum {

inline constexpr const char* kCurriculumFormat = "tee-curriculum";
inline constexpr int kCurriculumFormatVersion = 1;
// The start pose "neutral": the probe in the mid-oesophagus (at this patient's ME 4CH depth),
// unrotated, omniplane 0°, tip straight.
inline constexpr const char* kNeutralStart = "neutral";
inline constexpr double kMaxTimeLimitS = 3600.0;

struct PassThresholds {
    double positionMm = probe::kReachedPositionMm;  // final transducer position error at most this
    double angleDeg = probe::kReachedAngleDeg;      // final image-plane angle error at most this
};

struct CurriculumTask {
    std::string id;                    // unique within the curriculum
    std::string title;                 // shown in the task list ("" = the goal view's name and title)
    std::string patient;               // a patient ID of the curriculum's cohort
    std::string goalView;              // a view catalogue ID
    std::string templatePatient;       // goal image from this patient's own view ("" = the task's patient)
    std::string start = kNeutralStart; // "neutral" or a view catalogue ID
    bool guidance = true;              // arrows, the exact hint and the autopilot allowed in practice
    double timeLimitS = 180.0;         // the attempt ends (and fails) after this
    PassThresholds pass;
};

struct Curriculum {
    std::string id;           // stable: progress is stored under it
    std::string title;
    std::string description;
    std::string cohort = "default";  // the patients' cohort: default or laa
    std::vector<CurriculumTask> tasks;
    std::string path;         // the file it was read from ("" when parsed from text)

    // Throws teesim::Error for an unknown task ID.
    const CurriculumTask& task(const std::string& id) const;
    int taskIndex(const std::string& id) const;  // -1 when absent
};

// Parses and validates; throws teesim::Error "<source>: task N 'id': field 'f' ...".
Curriculum parseCurriculum(const Json& j, const std::string& source);
Curriculum loadCurriculum(const std::string& path);
// Every *.json file of the folders, folder by folder, each in name order. A file that does not
// load is skipped and its error appended to `errors`; curricula sharing an ID are refused after
// the first.
std::vector<Curriculum> loadCurricula(const std::vector<std::string>& dirs, std::vector<std::string>& errors);
// The shipped curricula's folder: resources/curricula.
std::string shippedCurriculaDir();

// A task's display title: its own, or the goal view's "ME 4CH — Mid-oesophageal four-chamber".
std::string taskTitle(const CurriculumTask& t);

} // namespace teesim::curriculum
