// The cardiac cycle's curves: the LV ejects its set EF and ejection ends at its set time; the
// stages follow one another; the loop closes without a jump; the RV ejects the LV's stroke
// volume times its ratio; the atria are largest when the mitral valve opens and back at the R
// wave; MAPSE, TAPSE and the wall's thickening peak at end-systole; the mitral valve is shut in
// systole and open in E and A, the aortic valve open in ejection only; the parameters are
// declared once, range-checked by their JSON keys, and the cohort's draw is in range.

#include "anatomy/cardiac_cycle.h"
#include "test_util.h"

#include <QtTest/QtTest>

#include <cmath>

using namespace teesim;
using anatomy::CardiacCycle;
using anatomy::CardiacStage;

namespace {
constexpr int kSamples = 2000;  // phases sampled over one cycle
}

class TestCardiacCycle : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void theLvEjectsItsEjectionFractionOnTime() {
        for (const double bpm : {40.0, 70.0, 110.0, 150.0})
            for (const double ef : {0.15, 0.62, 0.80}) {
                anatomy::CardiacParameters p;
                p.heartRateBpm = bpm;
                p.ejectionFraction = ef;
                const CardiacCycle c(p);
                double lo = 1e9, hi = -1e9, minPhase = 0;
                for (int i = 0; i < kSamples; ++i) {
                    const double v = c.lvVolume(i / double(kSamples));
                    if (v < lo - 1e-12) lo = v, minPhase = i / double(kSamples);
                    hi = std::max(hi, v);
                }
                QVERIFY(std::abs(hi - 1) < 1e-12);
                QVERIFY(std::abs((hi - lo) / hi - ef) < 1e-9);  // the EF the curve ejects
                // End-systole at the set time, within a sample.
                QVERIFY(std::abs(c.secondsOf(minPhase) - c.timing().ejectionEndS) <= c.cycleS() / kSamples + 1e-12);
            }
        const CardiacCycle rest;
        QVERIFY(std::abs(rest.timing().ejectionEndS / rest.cycleS() - 0.37) < 0.01);  // ends near 37 % of the cycle at 70 bpm
    }

    void theStagesFollowEachOther() {
        const CardiacCycle c;
        const std::vector<CardiacStage> order = {CardiacStage::IsovolumicContraction, CardiacStage::Ejection, CardiacStage::IsovolumicRelaxation,
                                                 CardiacStage::RapidFilling, CardiacStage::Diastasis, CardiacStage::AtrialContraction};
        size_t k = 0;
        for (int i = 0; i < kSamples; ++i) {
            const CardiacStage s = c.stage(i / double(kSamples));
            if (s != order[k]) QCOMPARE(int(s), int(order[++k]));
        }
        QCOMPARE(k, order.size() - 1);
        // The volume holds still while the valves are shut.
        QCOMPARE(c.lvVolume(0.5 * c.timing().contractionEndS / c.cycleS()), 1.0);
        const double ivr = 0.5 * (c.timing().ejectionEndS + c.timing().relaxationEndS) / c.cycleS();
        QVERIFY(std::abs(c.lvVolume(ivr) - (1 - c.parameters().ejectionFraction)) < 1e-12);
    }

    void theLoopClosesWithoutAJump() {
        const CardiacCycle c;
        double largestStep = 0;
        for (int i = 1; i < kSamples; ++i) largestStep = std::max(largestStep, std::abs(c.lvVolume(i / double(kSamples)) - c.lvVolume((i - 1) / double(kSamples))));
        const double wrap = std::abs(c.lvVolume(1 - 1.0 / kSamples) - c.lvVolume(0));
        QVERIFY2(wrap <= largestStep, qPrintable(QString("%1 > %2").arg(wrap).arg(largestStep)));
        QVERIFY(std::abs(c.laVolume(1 - 1e-9, 0.5) - c.laVolume(0, 0.5)) < 1e-6);
        QCOMPARE(c.phaseAt(c.cycleS() * 2.25), 0.25);
        QVERIFY(std::abs(c.phaseAt(-0.25 * c.cycleS()) - 0.75) < 1e-12);
    }

    void theOtherChambersAreConsistent() {
        anatomy::CardiacParameters p;
        p.rvStrokeRatio = 1.03;
        const CardiacCycle c(p);
        const double rvEdOverLvEd = 1.2, laEdOverLvEd = 0.45, raEdOverRvEd = 0.4;
        double rvLo = 1e9, laHi = -1e9, laHiPhase = 0, laLo = 1e9, laLoPhase = 0;
        for (int i = 0; i < kSamples; ++i) {
            const double phase = i / double(kSamples);
            rvLo = std::min(rvLo, c.rvVolume(phase, rvEdOverLvEd));
            const double la = c.laVolume(phase, laEdOverLvEd);
            if (la > laHi) laHi = la, laHiPhase = phase;
            if (la < laLo) laLo = la, laLoPhase = phase;
            QVERIFY(c.raVolume(phase, raEdOverRvEd, rvEdOverLvEd) > 0);
        }
        // RV stroke volume (in LV end-diastolic units) = the LV's times the ratio, within ± 5 %.
        const double rvStroke = (1 - rvLo) * rvEdOverLvEd, lvStroke = p.ejectionFraction;
        QVERIFY(std::abs(rvStroke / lvStroke - 1) <= 0.05);
        QVERIFY(std::abs(rvStroke / lvStroke - p.rvStrokeRatio) < 1e-9);
        // The LA is largest when the mitral valve opens and smallest at the R wave, after the
        // atrial kick, at its end-diastolic volume.
        QVERIFY(std::abs(c.secondsOf(laHiPhase) - c.timing().relaxationEndS) <= c.cycleS() / kSamples + 1e-12);
        QCOMPARE(laLoPhase, 0.0);
        QCOMPARE(laLo, 1.0);
        QVERIFY(laHi > 1.3);
        // The veins fill the atrium at every moment: its volume never falls faster than the LV fills.
        for (int i = 1; i < kSamples; ++i) {
            const double p0 = (i - 1) / double(kSamples), p1 = i / double(kSamples);
            const double laDrop = (c.laVolume(p0, laEdOverLvEd) - c.laVolume(p1, laEdOverLvEd)) * laEdOverLvEd, lvGain = c.lvVolume(p1) - c.lvVolume(p0);
            QVERIFY(laDrop <= std::max(0.0, lvGain) + 1e-12);
        }
    }

    void theAnnuliTheWallAndTheValvesMove() {
        const CardiacCycle c;
        const double es = c.timing().ejectionEndS / c.cycleS();
        QVERIFY(std::abs(c.mitralAnnulusMm(es) - c.parameters().mapseMm) < 1e-9);
        QVERIFY(std::abs(c.tricuspidAnnulusMm(es) - c.parameters().tapseMm) < 1e-9);
        QCOMPARE(c.mitralAnnulusMm(0), 0.0);
        QVERIFY(std::abs(c.wallThicknessRatio(es) - (1 + c.parameters().wallThickening)) < 1e-9);
        auto at = [&](double s) { return s / c.cycleS(); };
        const anatomy::CardiacTiming& t = c.timing();
        const double midSystole = at(0.5 * (t.contractionEndS + t.ejectionEndS));
        const double earlyDiastole = at(0.5 * (t.relaxationEndS + t.rapidFillingEndS));
        const double atrial = at(0.5 * (t.atrialStartS + t.cycleS));
        QCOMPARE(c.mitralOpening(midSystole), 0.0);
        QCOMPARE(c.mitralOpening(earlyDiastole), 1.0);
        QCOMPARE(c.mitralOpening(atrial), 1.0);
        QVERIFY(c.mitralOpening(at(0.5 * (t.rapidFillingEndS + t.atrialStartS))) < 1.0);  // partly closed in diastasis
        QCOMPARE(c.aorticOpening(midSystole), 1.0);
        for (const double phase : {0.0, earlyDiastole, atrial}) QCOMPARE(c.aorticOpening(phase), 0.0);
    }

    void theParametersAreDeclaredAndChecked() {
        anatomy::CardiacParameters p;
        p.heartRateBpm = 88;
        QCOMPARE(anatomy::CardiacParameters::fromJson(p.toJson(), "test").heartRateBpm, 88.0);
        Json bad = p.toJson();
        bad["heart_rate_bpm"] = 30;
        const std::string e = testing::errorOf([&] { anatomy::CardiacParameters::fromJson(bad, "patient"); });
        QVERIFY2(e.find("heart_rate_bpm") != std::string::npos && e.find("40") != std::string::npos && e.find("150") != std::string::npos, e.c_str());
        for (const auto& f : anatomy::CardiacParameters::fields()) QVERIFY2(p.toJson().contains(f.key), f.key);
        for (uint64_t seed = 1; seed < 200; ++seed) {
            const anatomy::CardiacParameters d = anatomy::cohortCardiacParameters(seed);
            QVERIFY(d.heartRateBpm >= 55 && d.heartRateBpm <= 95 && d.ejectionFraction >= 0.55 && d.ejectionFraction <= 0.70);
            QVERIFY(d.mapseMm >= 12 && d.mapseMm <= 16 && d.tapseMm >= 18 && d.tapseMm <= 25);
            QCOMPARE(anatomy::cohortCardiacParameters(seed).heartRateBpm, d.heartRateBpm);  // deterministic
        }
        QVERIFY(anatomy::cohortCardiacParameters(1).heartRateBpm != anatomy::cohortCardiacParameters(2).heartRateBpm);
    }
};

QTEST_GUILESS_MAIN(TestCardiacCycle)
#include "test_cardiac_cycle.moc"
