// Navigation videos: the exact-hint autopilot from ME 4CH to ME LAX written as an animated PNG
// and (where OpenCV has FFmpeg) as MP4: one frame per state, the three panels where they belong
// (the live panel changes with the probe, the goal panel does not), refusals of bad requests.

#include "common/error.h"
#include "env/patient_bank.h"
#include "probe/expert.h"
#include "video/navigation_video.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include <QTemporaryDir>
#include <QtTest/QtTest>

using namespace teesim;

class TestVideo : public QObject {
    Q_OBJECT
private:
    env::PatientContextPtr m_ctx;
    std::vector<video::VideoFrame> m_frames;

    double meanDiff(const cv::Mat& a, const cv::Mat& b, int panel) const {
        const cv::Rect r(panel * video::kPanelPx, video::kCaptionPx + 20, video::kPanelPx, video::kPanelPx - 20);
        cv::Mat d;
        cv::absdiff(a(r), b(r), d);
        return cv::mean(d)[0];
    }

private Q_SLOTS:
    void initTestCase() {
        env::PatientBank bank(anatomy::Cohort::byName("default"));
        m_ctx = bank.get("P006");
        const auto run = probe::expertPath(*m_ctx->kinematics, m_ctx->limits, m_ctx->viewStates.at("me_4ch"), m_ctx->viewStates.at("me_lax"));
        QVERIFY(run.reached);
        QVERIFY(run.moves() >= 5);
        for (size_t i = 0; i < run.states.size(); ++i) m_frames.push_back({run.states[i], "step " + std::to_string(i)});
    }

    void anAnimatedPngHasEveryFrameAndItsPanels() {
        QTemporaryDir dir;
        const std::string path = dir.filePath("run.png").toStdString();
        const auto goal = m_ctx->viewStates.at("me_lax");
        const video::VideoResult v = video::writeNavigationVideo(path, *m_ctx, *m_ctx, goal, goal, m_frames, 4);
        QCOMPARE(v.format, std::string("apng"));
        QCOMPARE(v.path, path);
        QCOMPARE(v.frames, int(m_frames.size()));
        QCOMPARE(video::apngFrameCount(path), int(m_frames.size()));
        const cv::Mat first = cv::imread(path);  // a plain PNG reader sees the first frame
        QCOMPARE(first.cols, 3 * video::kPanelPx);
        QCOMPARE(first.rows, video::kCaptionPx + video::kPanelPx);
        // The first frame's live panel is ME 4CH, its goal panel ME LAX: they differ (the goal
        // panel copied over the live one changes it); the 3D panel is drawn, not left black.
        cv::Mat shifted = first.clone();
        first(cv::Rect(video::kPanelPx, 0, video::kPanelPx, first.rows)).copyTo(shifted(cv::Rect(0, 0, video::kPanelPx, first.rows)));
        QVERIFY(meanDiff(first, shifted, 0) > 5);
        QVERIFY(cv::mean(first(cv::Rect(2 * video::kPanelPx, video::kCaptionPx, video::kPanelPx, video::kPanelPx)))[0] > 20);
    }

    void anMp4HasEveryFrame() {
        if (!video::mp4Available()) QSKIP("OpenCV without FFmpeg here: videos are animated PNGs");
        QTemporaryDir dir;
        const std::string path = dir.filePath("run.mp4").toStdString();
        const auto goal = m_ctx->viewStates.at("me_lax");
        const video::VideoResult v = video::writeNavigationVideo(path, *m_ctx, *m_ctx, goal, goal, m_frames, 8);
        QCOMPARE(v.format, std::string("mp4"));
        cv::VideoCapture in(path);
        QVERIFY(in.isOpened());
        std::vector<cv::Mat> read;
        for (cv::Mat f; in.read(f);) read.push_back(f.clone());
        QCOMPARE(int(read.size()), int(m_frames.size()));
        QCOMPARE(read.front().cols, 3 * video::kPanelPx);
        // The goal panel stays; the live panel moves from ME 4CH to ME LAX.
        QVERIFY(meanDiff(read.front(), read.back(), 1) < 3);
        QVERIFY(meanDiff(read.front(), read.back(), 0) > 5);
    }

    void badRequestsAreRefused() {
        const auto goal = m_ctx->viewStates.at("me_lax");
        QTemporaryDir dir;
        QVERIFY(dir.isValid());
        const std::string avi = dir.filePath("x.avi").toStdString(), png = dir.filePath("x.png").toStdString();
        QVERIFY_THROWS_EXCEPTION(Error, video::writeNavigationVideo(avi, *m_ctx, *m_ctx, goal, goal, m_frames, 8));
        QVERIFY_THROWS_EXCEPTION(Error, video::writeNavigationVideo(png, *m_ctx, *m_ctx, goal, goal, {}, 8));
        QVERIFY_THROWS_EXCEPTION(Error, video::writeNavigationVideo(png, *m_ctx, *m_ctx, goal, goal, m_frames, 0));
        QVERIFY(QDir(dir.path()).isEmpty());  // refused before anything is written
        QCOMPARE(video::apngFrameCount(dir.filePath("none.png").toStdString()), -1);
    }
};

QTEST_GUILESS_MAIN(TestVideo)
#include "test_video.moc"
