// The beating heart's motion, checked on the label maps it warps (voxels counted): the LV ejects
// its set EF with ejection ending on time, its myocardium keeps its volume while it thickens,
// the mitral annulus descends by MAPSE while the apex stays, the RV and the atria follow their
// curves (the LA largest at end-systole), the oesophagus and the descending aorta never move, the
// loop closes without a jump, the mitral leaflets shut in systole and open in E and the aortic
// cusps open in ejection, φ = 0 is the identity and the output is the same bit for bit; a map
// without an LV is refused.

#include "anatomy/heart_motion.h"
#include "anatomy/patient.h"
#include "anatomy/phantom_generator.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"
#include "test_util.h"

#include <QtTest/QtTest>

#include <chrono>
#include <cmath>
#include <map>
#include <memory>

using namespace teesim;
using namespace teesim::anatomy;

namespace {

constexpr int kPhases = 40;  // the cycle's samples for the volume curves

struct Case {
    Phantom phantom;
    CardiacParameters parameters;
    std::unique_ptr<HeartMotion> motion;
};

double count(const LabelVolume& v, std::initializer_list<uint8_t> ls) {
    const auto h = v.histogram();
    double n = 0;
    for (const uint8_t l : ls) n += double(h[l]);
    return n;
}

double phaseOfSeconds(const CardiacCycle& c, double s) { return s / c.cycleS(); }

// The LV's mean wall thickness at mid-ventricle: myocardium voxels along rays across the long axis
// through the point at half the (current) length, in eight directions.
double wallThicknessMm(const LabelVolume& v, const Vec3& apex, const Vec3& mitral) {
    const Vec3 u = (apex - mitral).normalized(), mid = 0.5 * (apex + mitral);
    const Vec3 e1 = anyPerpendicular(u), e2 = u.cross(e1);
    const double step = 0.25;
    double total = 0;
    for (int a = 0; a < 8; ++a) {
        const double ang = a * kPi / 4;
        const Vec3 dir = std::cos(ang) * e1 + std::sin(ang) * e2;
        double inWall = 0;
        for (double s = 0; s < 70; s += step) inWall += v.atWorld(mid + s * dir) == labels::kMyocardium ? step : 0;
        total += inWall;
    }
    return total / 8;
}

}  // namespace

class TestHeartMotion : public QObject {
    Q_OBJECT
    std::map<QString, Case> m_cases;

    Case& caseFor(const QString& name) {
        auto it = m_cases.find(name);
        if (it != m_cases.end()) return it->second;
        Case c;
        const uint64_t seed = name.startsWith("ef") ? 7 : name.toULongLong();
        c.phantom = PhantomGenerator(seed).generate();
        c.parameters = cohortCardiacParameters(seed);
        if (name == "ef40") c.parameters.ejectionFraction = 0.40;
        if (name == "ef70") c.parameters.ejectionFraction = 0.70;
        const auto t0 = std::chrono::steady_clock::now();
        c.motion = std::make_unique<HeartMotion>(c.phantom.volume, c.phantom.landmarks, c.parameters);
        const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const HeartMotion::Measured& m = c.motion->measured();
        qInfo("%s: construction %.2f s; ED LV %.1f RV %.1f LA %.1f RA %.1f myocardium %.1f mL; ES field/target LV %.3f/%.3f RV "
              "%.3f/%.3f LA %.3f/%.3f RA %.3f/%.3f",
              qPrintable(name), s, m.lvMl, m.rvMl, m.laMl, m.raMl, m.myocardiumMl, m.lvEsField, m.lvEsTarget, m.rvEsField,
              m.rvEsTarget, m.laEsField, m.laEsTarget, m.raEsField, m.raEsTarget);
        return m_cases.emplace(name, std::move(c)).first->second;
    }

    static void addCases() {
        QTest::addColumn<QString>("name");
        for (const char* n : {"3", "11", "ef40", "ef70"}) QTest::newRow(n) << QString(n);
    }

private Q_SLOTS:
    void aMapWithoutAnLvIsRefused() {
        Phantom ph = PhantomGenerator(5).generate();
        QVERIFY(HeartMotion::refusal(ph.volume, ph.landmarks).empty());
        for (uint8_t& l : ph.volume.voxels)
            if (l == labels::kVentricleLeft) l = labels::kSoftTissue;
        const std::string why = HeartMotion::refusal(ph.volume, ph.landmarks);
        QVERIFY2(why.find("heart_ventricle_left") != std::string::npos && why.find("static") != std::string::npos, why.c_str());
        const std::string e = testing::errorOf([&] { HeartMotion(ph.volume, ph.landmarks, CardiacParameters{}); });
        QCOMPARE(e, why);
    }

    void theLvEjectsItsEjectionFractionOnTime_data() { addCases(); }
    void theLvEjectsItsEjectionFractionOnTime() {
        QFETCH(QString, name);
        Case& c = caseFor(name);
        const CardiacCycle& cycle = c.motion->cycle();
        const double ed = count(c.phantom.volume, {labels::kVentricleLeft});
        const double myoEd = count(c.phantom.volume, {labels::kMyocardium});
        std::vector<double> lv(kPhases), myo(kPhases);
        double seconds = 0;
        for (int i = 0; i < kPhases; ++i) {
            const auto t0 = std::chrono::steady_clock::now();
            const LabelVolume v = c.motion->labelsAt(i / double(kPhases));
            seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            lv[size_t(i)] = count(v, {labels::kVentricleLeft});
            myo[size_t(i)] = count(v, {labels::kMyocardium});
        }
        const double lo = *std::min_element(lv.begin(), lv.end());
        const double ef = (ed - lo) / ed;
        // End of ejection: the first sample within half a per cent of ED above the minimum.
        int first = 0;
        while (lv[size_t(first)] - lo > 0.005 * ed) ++first;
        const double esPhase = cycle.timing().ejectionEndS / cycle.cycleS();
        const double myoLo = *std::min_element(myo.begin(), myo.end()) / myoEd,
                     myoHi = *std::max_element(myo.begin(), myo.end()) / myoEd;
        qInfo("%s: EF set %.3f measured %.3f (error %+.2f points); ejection ends at %.3f, measured %.3f; myocardium %.3f..%.3f "
              "of ED; %.3f s per phase",
              qPrintable(name), c.parameters.ejectionFraction, ef, 100 * (ef - c.parameters.ejectionFraction), esPhase,
              first / double(kPhases), myoLo, myoHi, seconds / kPhases);
        QVERIFY(std::abs(ef - c.parameters.ejectionFraction) <= 0.02);
        QVERIFY(std::abs(first / double(kPhases) - esPhase) <= 0.03);
        QVERIFY(myoLo >= 0.95 && myoHi <= 1.05);
    }

    void theWallThickensAndTheBaseDescends_data() { addCases(); }
    void theWallThickensAndTheBaseDescends() {
        QFETCH(QString, name);
        Case& c = caseFor(name);
        const CardiacCycle& cycle = c.motion->cycle();
        const Landmarks& lm = c.phantom.landmarks;
        const Vec3 u = (lm.lvApex - lm.mitralCentre).normalized();
        double mapseErrorMm = 0, apexMm = 0;
        for (int i = 0; i <= 100; ++i) {
            const double phase = i / 100.0;
            const HeartMotion::Frame f = c.motion->frame(phase);
            const double descent = (f.displace(lm.mitralCentre) - lm.mitralCentre).dot(u);
            QVERIFY2(std::abs(descent - cycle.mitralAnnulusMm(phase)) <= 1.0,
                     qPrintable(QString("%1 at %2").arg(descent).arg(phase)));
            QVERIFY((f.displace(lm.lvApex) - lm.lvApex).norm() < 3.0);
            mapseErrorMm = std::max(mapseErrorMm, std::abs(descent - cycle.mitralAnnulusMm(phase)));
            apexMm = std::max(apexMm, (f.displace(lm.lvApex) - lm.lvApex).norm());
        }
        qInfo(
            "%s: the mitral centre's descent off MAPSE(phase) by at most %.2g mm (MAPSE %.1f mm); the apex moves at most %.2g mm",
            qPrintable(name), mapseErrorMm, c.parameters.mapseMm, apexMm);
        const double es = cycle.timing().ejectionEndS / cycle.cycleS();
        // On the label maps: the shut mitral valve (a flat sheet across the annulus) when ejection
        // starts and at its end lies lower towards the apex by MAPSE.
        auto valveHeightMm = [&](double phase) {
            const LabelVolume v = c.motion->labelsAt(phase);
            double sum = 0, n = 0;
            for (int k = 0; k < v.dims.z(); ++k)
                for (int j = 0; j < v.dims.y(); ++j)
                    for (int i = 0; i < v.dims.x(); ++i) {
                        const Vec3 q = v.worldOf(i, j, k) - lm.mitralCentre;
                        if (v.at(i, j, k) == labels::kValveMitral && q.norm() < 30) sum += q.dot(u), n += 1;
                    }
            return sum / n;
        };
        const double start = cycle.timing().contractionEndS / cycle.cycleS();
        const double labelMapse = valveHeightMm(es) - valveHeightMm(start);
        const double labelMapseSet = cycle.mitralAnnulusMm(es) - cycle.mitralAnnulusMm(start);
        qInfo("%s: on the label maps the shut mitral valve descends %.2f mm over ejection (MAPSE %.2f mm)", qPrintable(name),
              labelMapse, labelMapseSet);
        QVERIFY(std::abs(labelMapse - labelMapseSet) <= 1.0);
        const HeartMotion::Frame f = c.motion->frame(es);
        const double before = wallThicknessMm(c.phantom.volume, lm.lvApex, lm.mitralCentre);
        const double after = wallThicknessMm(c.motion->labelsAt(es), f.displace(lm.lvApex), f.displace(lm.mitralCentre));
        qInfo("%s: mid-ventricular wall %.1f -> %.1f mm at end-systole (x%.2f; set thickening x%.2f)", qPrintable(name), before,
              after, after / before, 1 + c.parameters.wallThickening);
        // Thickening by the set share, within the measure's resolution (a 1.5 mm voxel in ~10 mm).
        QVERIFY(std::abs(after / before - (1 + c.parameters.wallThickening)) < 0.1);
    }

    void theOtherChambersFollowTheirCurves_data() { addCases(); }
    void theOtherChambersFollowTheirCurves() {
        QFETCH(QString, name);
        Case& c = caseFor(name);
        const CardiacCycle& cycle = c.motion->cycle();
        const CardiacTiming& t = cycle.timing();
        const LabelVolume& ed = c.phantom.volume;
        const double rv0 = count(ed, {labels::kVentricleRight}),
                     la0 = count(ed, {labels::kAtriumLeft, labels::kAtrialAppendageLeft}),
                     ra0 = count(ed, {labels::kAtriumRight});
        const double es = phaseOfSeconds(cycle, t.ejectionEndS),
                     midDiastole = phaseOfSeconds(cycle, 0.5 * (t.rapidFillingEndS + t.atrialStartS));
        for (const double phase : {es, midDiastole}) {
            const LabelVolume v = c.motion->labelsAt(phase);
            const double rv = count(v, {labels::kVentricleRight}) / rv0,
                         la = count(v, {labels::kAtriumLeft, labels::kAtrialAppendageLeft}) / la0,
                         ra = count(v, {labels::kAtriumRight}) / ra0;
            const double rvT = c.motion->rvTarget(phase), laT = c.motion->laTarget(phase), raT = c.motion->raTarget(phase);
            qInfo("%s at %.3f: RV %.3f (target %.3f) LA %.3f (%.3f) RA %.3f (%.3f)", qPrintable(name), phase, rv, rvT, la, laT,
                  ra, raT);
            QVERIFY(std::abs(rv / rvT - 1) <= 0.10);
            QVERIFY(std::abs(la / laT - 1) <= 0.10);
            QVERIFY(std::abs(ra / raT - 1) <= 0.10);
        }
        // The LA is largest near end-systole (its reservoir phase ends when the mitral valve opens).
        double best = 0, bestPhase = 0;
        for (int i = 0; i < 20; ++i) {
            const double phase = i / 20.0;
            const double la = count(c.motion->labelsAt(phase), {labels::kAtriumLeft, labels::kAtrialAppendageLeft});
            if (la > best) best = la, bestPhase = phase;
        }
        QVERIFY2(bestPhase >= es - 0.05 && bestPhase <= phaseOfSeconds(cycle, t.relaxationEndS) + 0.05,
                 qPrintable(QString::number(bestPhase)));
    }

    void theOesophagusAndTheDescendingAortaStayStill() {
        Case& c = caseFor("3");
        const LabelVolume& ed = c.phantom.volume;
        const Landmarks& lm = c.phantom.landmarks;
        // The descending aorta: the aorta behind the LA, below the arch.
        std::vector<size_t> still;
        for (int k = 0; k < ed.dims.z(); ++k)
            for (int j = 0; j < ed.dims.y(); ++j)
                for (int i = 0; i < ed.dims.x(); ++i) {
                    const uint8_t l = ed.at(i, j, k);
                    const Vec3 p = ed.worldOf(i, j, k);
                    if (l == labels::kEsophagus ||
                        (l == labels::kAorta && p.y() < lm.laCentre.y() - 20 && p.z() < lm.laCentre.z() + 30))
                        still.push_back(ed.index(i, j, k));
                }
        QVERIFY(still.size() > 1000);
        for (int i = 0; i < 10; ++i) {
            const double phase = i / 10.0 + 0.03;
            const LabelVolume v = c.motion->labelsAt(phase);
            for (const size_t n : still) QCOMPARE(v.voxels[n], ed.voxels[n]);
            for (size_t n = 0; n < v.voxels.size(); ++n)
                if (v.voxels[n] == labels::kEsophagus) QCOMPARE(ed.voxels[n], uint8_t(labels::kEsophagus));
            const HeartMotion::Frame f = c.motion->frame(phase);
            QCOMPARE(f.displace(lm.descendingAorta), lm.descendingAorta);
            // Their meshes' vertices stay too (a voxel's corner is as near as a vertex comes).
            for (size_t n = 0; n < still.size(); n += 7) {
                const size_t i = still[n] % size_t(ed.dims.x()), j = still[n] / size_t(ed.dims.x()) % size_t(ed.dims.y()),
                             k = still[n] / (size_t(ed.dims.x()) * size_t(ed.dims.y()));
                const Vec3 corner = ed.worldOf(int(i), int(j), int(k)) + 0.5 * ed.spacingMm;
                QCOMPARE(f.displace(corner), corner);
            }
        }
    }

    void phaseZeroIsTheIdentityAndTheLoopCloses() {
        Case& c = caseFor("11");
        const LabelVolume& ed = c.phantom.volume;
        QVERIFY(c.motion->labelsAt(0) == ed);
        QVERIFY(c.motion->labelsAt(1) == ed);
        auto differing = [](const LabelVolume& a, const LabelVolume& b) {
            size_t n = 0;
            for (size_t i = 0; i < a.voxels.size(); ++i) n += a.voxels[i] != b.voxels[i];
            return n;
        };
        const size_t wrap = differing(c.motion->labelsAt(0.999), ed);
        const size_t neighbours = differing(c.motion->labelsAt(0.5), c.motion->labelsAt(0.5 + 1.0 / 30));
        QVERIFY2(wrap <= neighbours, qPrintable(QString("%1 > %2").arg(wrap).arg(neighbours)));
        // The forward map: the identity at 0, close to it just before the loop closes, continuous in space.
        const HeartMotion::Frame f0 = c.motion->frame(0), fEnd = c.motion->frame(0.999), fa = c.motion->frame(0.5),
                                 fb = c.motion->frame(0.5 + 1.0 / 30);
        double wrapMm = 0, frameMm = 0, jumpMm = 0;
        const HeartMotion::Box b = c.motion->movingBox();
        for (int k = b.lo.z(); k <= b.hi.z(); k += 3)
            for (int j = b.lo.y(); j <= b.hi.y(); j += 3)
                for (int i = b.lo.x(); i <= b.hi.x(); i += 3) {
                    const Vec3 p = ed.worldOf(i, j, k);
                    QCOMPARE(f0.displace(p), p);
                    wrapMm = std::max(wrapMm, (fEnd.displace(p) - p).norm());
                    frameMm = std::max(frameMm, (fb.displace(p) - fa.displace(p)).norm());
                    const Vec3 e(0.01, 0.01, 0.01);
                    jumpMm = std::max(jumpMm, (fa.displace(p + e) - fa.displace(p) - e).norm());
                }
        qInfo("largest motion between phases 0.999 and 0: %.3f mm; between neighbouring frames: %.3f mm; over 0.017 mm: %.4f mm",
              wrapMm, frameMm, jumpMm);
        QVERIFY(wrapMm <= frameMm);
        QVERIFY(jumpMm < 0.05);
    }

    void theValvesOpenAndClose() {
        Case& c = caseFor("3");
        const CardiacCycle& cycle = c.motion->cycle();
        const CardiacTiming& t = cycle.timing();
        const Landmarks& lm = c.phantom.landmarks;
        const double midSystole = phaseOfSeconds(cycle, 0.5 * (t.contractionEndS + t.ejectionEndS));
        const double midE = phaseOfSeconds(cycle, 0.5 * (t.relaxationEndS + t.rapidFillingEndS));
        const double diastasis = phaseOfSeconds(cycle, 0.5 * (t.rapidFillingEndS + t.atrialStartS));
        // The mean height of a valve's voxels above its (moved) annulus centre, along its normal,
        // and the number of them near its axis (the orifice).
        auto valve = [&](const LabelVolume& v, uint8_t label, const Vec3& centre, const Vec3& normal, double phase,
                         double axisMm) {
            const Vec3 c0 = c.motion->displace(centre, phase);
            double sum = 0, n = 0, nearAxis = 0;
            for (int k = 0; k < v.dims.z(); ++k)
                for (int j = 0; j < v.dims.y(); ++j)
                    for (int i = 0; i < v.dims.x(); ++i) {
                        if (v.at(i, j, k) != label) continue;
                        const Vec3 q = v.worldOf(i, j, k) - c0;
                        if (q.norm() > 30) continue;
                        const double h = q.dot(normal);
                        sum += h, n += 1;
                        nearAxis += (q - h * normal).norm() < axisMm && std::abs(h) < 4;
                    }
            return std::make_pair(sum / std::max(n, 1.0), nearAxis);
        };
        const double mvAxisMm = 0.3 * c.phantom.parameters.mitralRadiusMm,
                     avAxisMm = 0.35 * c.phantom.parameters.aorticAnnulusRadiusMm;
        const auto mvShut =
            valve(c.motion->labelsAt(midSystole), labels::kValveMitral, lm.mitralCentre, lm.mitralNormal, midSystole, mvAxisMm);
        const auto mvOpen =
            valve(c.motion->labelsAt(midE), labels::kValveMitral, lm.mitralCentre, lm.mitralNormal, midE, mvAxisMm);
        const auto avShut = valve(c.motion->labelsAt(diastasis), labels::kValveAortic, lm.aorticValveCentre, lm.aorticRootAxis,
                                  diastasis, avAxisMm);
        const auto avOpen = valve(c.motion->labelsAt(midSystole), labels::kValveAortic, lm.aorticValveCentre, lm.aorticRootAxis,
                                  midSystole, avAxisMm);
        qInfo("mitral leaflets %.1f mm into the LV in systole, %.1f mm in E (near the axis: %.0f, %.0f voxels); aortic cusps "
              "%.1f mm "
              "above the annulus in diastole, %.1f mm in ejection (near the axis: %.0f, %.0f voxels)",
              mvShut.first, mvOpen.first, mvShut.second, mvOpen.second, avShut.first, avOpen.first, avShut.second, avOpen.second);
        QVERIFY(mvOpen.first - mvShut.first > 2.0);    // open towards the ventricle in E, flat when shut
        QVERIFY(mvShut.second > mvOpen.second);        // the shut leaflets meet near the axis
        QVERIFY(avOpen.first - avShut.first > 2.0);    // the cusps swing up into the root in ejection
        QVERIFY(avOpen.second < 0.5 * avShut.second);  // and leave the orifice
    }

    // Where the forward map folds (its Jacobian's determinant not positive: a mesh would turn inside
    // out there) at end-systole, when the heart has moved most: in under 1 % of the moving region.
    void theFieldHardlyFolds_data() { addCases(); }
    void theFieldHardlyFolds() {
        QFETCH(QString, name);
        Case& c = caseFor(name);
        const CardiacCycle& cycle = c.motion->cycle();
        const HeartMotion::Frame f = c.motion->frame(cycle.timing().ejectionEndS / cycle.cycleS());
        const LabelVolume& ed = c.phantom.volume;
        const HeartMotion::Box b = c.motion->movingBox();
        double moving = 0, folded = 0, heart = 0, heartFolded = 0;
        for (int k = b.lo.z(); k <= b.hi.z(); k += 2)
            for (int j = b.lo.y(); j <= b.hi.y(); j += 2)
                for (int i = b.lo.x(); i <= b.hi.x(); i += 2) {
                    const Vec3 p = ed.worldOf(i, j, k);
                    if (!f.moves(p)) continue;
                    const bool fold = f.jacobian(p) <= 0;
                    const uint8_t l = ed.at(i, j, k);
                    const bool inHeart = l >= labels::kAtriumLeft && l <= labels::kMyocardium;
                    moving += 1, folded += fold, heart += inHeart, heartFolded += fold && inHeart;
                }
        qInfo(
            "%s: the field folds at end-systole in %.3f %% of the moving region, %.3f %% of the chambers and the LV's myocardium",
            qPrintable(name), 100 * folded / moving, 100 * heartFolded / heart);
        QVERIFY(folded < 0.01 * moving);
    }

    void theSameInputGivesTheSameOutput() {
        Case& c = caseFor("3");
        // A patient's map and landmarks give the same motion as the bare map and landmarks.
        const Patient patient("phantom-3", c.phantom.volume, {}, Centreline(), c.phantom.landmarks);
        const HeartMotion again(patient, c.parameters);
        const double phase = 0.3;
        QVERIFY(again.labelsAt(phase) == c.motion->labelsAt(phase));
        const Vec3 p = c.phantom.landmarks.lvCentre + Vec3(3.3, -2.1, 1.7);
        QCOMPARE(again.displace(p, phase), c.motion->displace(p, phase));
    }
};

QTEST_GUILESS_MAIN(TestHeartMotion)
#include "test_heart_motion.moc"
