#pragma once
// Navigation videos, the way the seed paper shows its results: the live image, the goal image
// and a 3D view side by side, one frame per probe state, with a caption. MP4 through OpenCV's
// video writer (Debian's FFmpeg backend), or an animated PNG where that backend is missing.
// Written atomically.

#include "env/patient_bank.h"
#include "probe/probe_state.h"

#include <opencv2/core.hpp>

#include <array>
#include <optional>
#include <string>
#include <vector>

namespace teesim::video {

inline constexpr int kPanelPx = 256;          // each of the three panels
inline constexpr int kCaptionPx = 28;         // the caption band above them
inline constexpr double kDefaultFps = 8.0;

// The 3D view of a video frame: the heart's chambers, vessels, valves and the oesophagus,
// flat-shaded (software painter's algorithm, seen from the patient's left front), with the
// live image sector (light blue) and the goal sector (green).
class AnatomySketch {
public:
    AnatomySketch(const env::PatientContext& ctx, int sizePx);
    cv::Mat draw(const probe::ProbeState& live, const std::optional<probe::ProbeState>& goal) const;  // BGR

private:
    cv::Point2f project(const Vec3& p) const;
    const env::PatientContext& m_ctx;
    int m_size;
    Vec3 m_centre, m_right, m_up;
    double m_pxPerMm = 1;
    cv::Mat m_anatomy;  // the static layer
};

struct VideoFrame {
    probe::ProbeState state;
    std::string caption;  // ASCII (OpenCV's fonts)
};

struct VideoResult {
    std::string path;    // the file written (.png when MP4 was not available)
    std::string format;  // "mp4" or "apng"
    int frames = 0;
};

// The goal image shows goalImageState in goalCtx (the patient's own view, or a template
// patient's); the 3D view marks goalPose in ctx.
VideoResult writeNavigationVideo(const std::string& path, const env::PatientContext& ctx, const env::PatientContext& goalCtx,
                                 const probe::ProbeState& goalImageState, const std::optional<probe::ProbeState>& goalPose,
                                 const std::vector<VideoFrame>& frames, double fps = kDefaultFps);

// True when OpenCV can write MP4 here.
bool mp4Available();
// The frame count of an animated PNG written here (1 for a plain PNG); -1 when the file is missing or not a PNG.
int apngFrameCount(const std::string& path);

} // namespace teesim::video
