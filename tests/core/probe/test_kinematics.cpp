#include "common/rng.h"
#include "probe/kinematics.h"
#include "probe/probe_state.h"

#include <QtTest/QtTest>

using namespace teesim;
using namespace teesim::probe;

namespace {
// A vertical oesophagus (superior -> inferior along -z) with a gentle anterior bend.
anatomy::Centreline makeCentreline() {
    std::vector<Vec3> pts;
    for (double z = 100; z >= -100; z -= 2) pts.emplace_back(0, 0.0005 * (100 - z) * (100 - z) * 0.2, z);
    return anatomy::Centreline(pts, 8.0);
}
} // namespace

class TestKinematics : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void namedDofsAreOneVector() {
        ProbeState s{40, -20, 30, -10, 5};  // the DOFs in order
        QCOMPARE(s.toArray(), (DofVector{40, -20, 30, -10, 5}));
        QVERIFY(ProbeState::fromArray(s.toArray()) == s);
        const std::array<const double*, kDof> named = {&s.advanceMm, &s.rotationDeg, &s.omniplaneDeg, &s.anteflexDeg, &s.lateralFlexDeg};
        for (int d = 0; d < kDof; ++d) QCOMPARE(&s[d], named[size_t(d)]);
        s[2] = 90;
        QCOMPARE(s.omniplaneDeg, 90.0);
        QCOMPARE(ProbeState{}.toArray(), DofVector{});
        QCOMPARE(ActionScale{}.toArray(), (DofVector{2, 3, 5, 3, 3}));
        QCOMPARE((ActionScale{} * 0.5).toArray(), (DofVector{1, 1.5, 2.5, 1.5, 1.5}));
    }

    void limitsClampEveryDof() {
        const anatomy::Centreline c = makeCentreline();
        const Kinematics k(c);
        const ProbeLimits lim = k.limits();
        const ProbeState wild{1e4, -500, 400, 300, -300};
        const ProbeState s = lim.clamp(wild);
        QVERIFY(lim.contains(s));
        QCOMPARE(s.advanceMm, lim.advanceMaxMm);
        QCOMPARE(s.rotationDeg, lim.rotationMinDeg);
        QCOMPARE(s.omniplaneDeg, 180.0);
        QCOMPARE(s.anteflexDeg, lim.anteflexMaxDeg);
        QCOMPARE(s.lateralFlexDeg, lim.lateralFlexMinDeg);
        QVERIFY(lim.advanceMaxMm + k.config().tipLengthMm <= c.lengthMm());
    }

    void actionsAreScaledAndClamped() {
        const anatomy::Centreline c = makeCentreline();
        const ProbeLimits lim = Kinematics(c).limits();
        const ActionScale scale;
        const ProbeState s0{50, 0, 90, 0, 0};
        const ProbeState s1 = applyAction(s0, {1, -1, 0.5, 0, 0}, scale, lim);
        QCOMPARE(s1.advanceMm, 50 + scale.advanceMm);
        QCOMPARE(s1.rotationDeg, -scale.rotationDeg);
        QCOMPARE(s1.omniplaneDeg, 90 + 0.5 * scale.omniplaneDeg);
        // Components beyond +-1 are clipped, not extrapolated; NaN does nothing.
        const ProbeState s2 = applyAction(s0, {7, 0, 0, -9, NAN}, scale, lim);
        QCOMPARE(s2.advanceMm, 50 + scale.advanceMm);
        QCOMPARE(s2.anteflexDeg, -scale.anteflexDeg);
        QCOMPARE(s2.lateralFlexDeg, 0.0);
        // At a limit the state stays on it.
        const ProbeState edge{lim.advanceMaxMm, 0, 180, 0, 0};
        const ProbeState s3 = applyAction(edge, {1, 0, 1, 0, 0}, scale, lim);
        QCOMPARE(s3.advanceMm, lim.advanceMaxMm);
        QCOMPARE(s3.omniplaneDeg, 180.0);
    }

    void everyPoseStaysInsideTheWall() {
        const anatomy::Centreline c = makeCentreline();
        const Kinematics k(c);
        const ProbeLimits lim = k.limits();
        Rng rng(5);
        int pressed = 0;
        for (int i = 0; i < 2000; ++i) {
            const auto lo = lim.lower(), hi = lim.upper();
            probe::DofVector a;
            for (int d = 0; d < 5; ++d) a[d] = rng.uniform(lo[d], hi[d]);
            const ProbePose p = k.forward(ProbeState::fromArray(a));
            QVERIFY(c.distanceTo(p.plane.originMm) <= k.maxRadialOffsetMm() + 0.5);
            pressed += p.pressedOnWall;
            // The plane frame is orthonormal and right-handed.
            QVERIFY((p.plane.rotation.transpose() * p.plane.rotation - Mat3::Identity()).norm() < 1e-9);
            QVERIFY(std::abs(p.plane.rotation.determinant() - 1.0) < 1e-9);
        }
        QVERIFY(pressed > 0);  // strong flexion does press on the wall
    }

    void omniplaneConvention() {
        const anatomy::Centreline c = makeCentreline();
        const Kinematics k(c);
        // Straight probe at rotation 0: the beam looks anterior; at 0 deg the screen's right is
        // the patient's left (-x in RAS); at 90 deg it is cranial (+z).
        const ProbePose p0 = k.forward({60, 0, 0, 0, 0});
        QVERIFY(p0.plane.axial().y() > 0.95);
        QVERIFY(p0.plane.lateral().x() < -0.95);
        const ProbePose p90 = k.forward({60, 0, 90, 0, 0});
        QVERIFY(p90.plane.lateral().z() > 0.95);
        // 180 deg mirrors 0 deg.
        const ProbePose p180 = k.forward({60, 0, 180, 0, 0});
        QVERIFY((p180.plane.lateral() + p0.plane.lateral()).norm() < 1e-6);
        // The omniplane turns the plane about the beam: the beam is unchanged.
        QVERIFY((p90.plane.axial() - p0.plane.axial()).norm() < 1e-9);
        // Clockwise rotation turns the transducer to the patient's right (+x).
        QVERIFY(k.forward({60, 30, 0, 0, 0}).plane.axial().x() > 0.3);
        // Anteflexion tilts the beam cranially, retroflexion caudally.
        QVERIFY(k.forward({60, 0, 0, 30, 0}).plane.axial().z() > 0.3);
        QVERIFY(k.forward({60, 0, 0, -30, 0}).plane.axial().z() < -0.3);
        // Advancing moves the transducer caudally.
        QVERIFY(k.forward({80, 0, 0, 0, 0}).plane.originMm.z() < p0.plane.originMm.z() - 15);
    }

    void poseErrorMetrics() {
        ImagePlane a;
        a.originMm = Vec3(1, 2, 3);
        ImagePlane b = a;
        QCOMPARE(poseError(a, b).positionMm, 0.0);
        QVERIFY(poseError(a, b).angleDeg < 1e-6);
        b.originMm += Vec3(3, 4, 0);
        QVERIFY(std::abs(poseError(a, b).positionMm - 5.0) < 1e-12);
        b.rotation = rotationAboutDeg(Vec3(0.3, 1, 0.2), 30) * a.rotation;
        QVERIFY(std::abs(poseError(a, b).angleDeg - 30.0) < 1e-6);
        // Symmetric.
        QVERIFY(std::abs(poseError(b, a).angleDeg - 30.0) < 1e-6);
    }

    void motionIsContinuous() {
        const anatomy::Centreline c = makeCentreline();
        const Kinematics k(c);
        ProbeState s{40, -20, 30, -20, 10};
        ProbePose prev = k.forward(s);
        for (int i = 0; i < 50; ++i) {
            s.advanceMm += 0.5;
            s.anteflexDeg += 0.8;
            const ProbePose next = k.forward(s);
            const PoseError e = poseError(prev.plane, next.plane);
            QVERIFY(e.positionMm < 3.0 && e.angleDeg < 3.0);
            prev = next;
        }
    }
};

QTEST_APPLESS_MAIN(TestKinematics)
#include "test_kinematics.moc"
