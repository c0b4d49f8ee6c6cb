#include "anatomy/cohort.h"
#include "anatomy/phantom_generator.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"

#include <QtTest/QtTest>

using namespace teesim;
using namespace teesim::anatomy;

namespace {
double volumeMl(const LabelVolume& v, uint8_t label) { return v.histogram()[label] * v.voxelVolumeMl(); }

Vec3 centroidInSlab(const LabelVolume& v, uint8_t label, double zLo, double zHi) {
    Vec3 sum = Vec3::Zero();
    double n = 0;
    for (int k = 0; k < v.dims.z(); ++k)
        for (int j = 0; j < v.dims.y(); ++j)
            for (int i = 0; i < v.dims.x(); ++i) {
                const Vec3 p = v.worldOf(i, j, k);
                if (p.z() < zLo || p.z() > zHi || v.at(i, j, k) != label) continue;
                sum += p;
                n += 1;
            }
    return n > 0 ? Vec3(sum / n) : Vec3::Constant(NAN);
}
} // namespace

class TestPhantom : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void sameSeedSamePatientBitForBit() {
        const Phantom a = PhantomGenerator(123).generate();
        const Phantom b = PhantomGenerator(123).generate();
        QVERIFY(a.volume == b.volume);
        QCOMPARE(a.landmarks.lvApex, b.landmarks.lvApex);
        const Phantom c = PhantomGenerator(124).generate();
        QVERIFY(!(a.volume == c.volume));
    }

    void sizesArePhysiological_data() {
        QTest::addColumn<int>("seed");
        for (int s : {1, 2, 3, 4, 5, 6}) QTest::newRow(QByteArray::number(s).constData()) << s;
    }
    void sizesArePhysiological() {
        QFETCH(int, seed);
        const Phantom ph = PhantomGenerator(uint64_t(seed)).generate();
        const auto& v = ph.volume;
        const double lv = volumeMl(v, labels::kVentricleLeft), la = volumeMl(v, labels::kAtriumLeft);
        QVERIFY2(lv >= 85 && lv <= 165, qPrintable(QString("LV cavity %1 mL").arg(lv)));
        QVERIFY2(la >= 38 && la <= 82, qPrintable(QString("LA %1 mL").arg(la)));
        QVERIFY(ph.parameters.lvWallMm >= 8 && ph.parameters.lvWallMm <= 12);
        const double sinusDiam = 2 * ph.parameters.aorticSinusRadiusMm;
        QVERIFY2(sinusDiam >= 25 && sinusDiam <= 37, qPrintable(QString("aortic root %1 mm").arg(sinusDiam)));
        const double lvid = 2 * ph.parameters.lvCavityRadiusMm;
        QVERIFY(lvid >= 38 && lvid <= 58);
        QVERIFY(volumeMl(v, labels::kVentricleRight) > 20);
        QVERIFY(volumeMl(v, labels::kAtriumRight) > 20);
        // No LAA label in the default cohort's phantoms.
        QCOMPARE(volumeMl(v, labels::kAtrialAppendageLeft), 0.0);
    }

    void relationsAreAnatomical_data() { sizesArePhysiological_data(); }
    void relationsAreAnatomical() {
        QFETCH(int, seed);
        const Phantom ph = PhantomGenerator(uint64_t(seed)).generate();
        const auto& v = ph.volume;
        const Landmarks& L = ph.landmarks;
        const double z = L.laCentre.z();
        const Vec3 oes = centroidInSlab(v, labels::kEsophagus, z - 5, z + 5);
        const Vec3 la = centroidInSlab(v, labels::kAtriumLeft, z - 5, z + 5);
        const Vec3 ao = centroidInSlab(v, labels::kAorta, z - 5, z + 5);  // descending only at this level? take posterior part
        const Vec3 spine = centroidInSlab(v, labels::kSpine, z - 5, z + 5);
        // Oesophagus directly posterior to the LA: behind it, within the LA's width.
        QVERIFY(oes.y() < la.y() - 20);
        QVERIFY(std::abs(oes.x() - la.x()) < 25);
        // The tissue right in front of the oesophagus (within 25 mm) reaches the LA.
        bool laInFront = false;
        for (double dy = 8; dy < 30; dy += 1) laInFront |= v.atWorld(oes + Vec3(0, dy, 0)) == labels::kAtriumLeft;
        QVERIFY(laInFront);
        // Descending aorta: left of and posterior to the oesophagus at LA level (voxels behind the LA).
        const Vec3 descending = centroidInSlab(v, labels::kAorta, z - 40, z - 20);
        QVERIFY2(descending.x() < oes.x() - 10, "descending aorta not left of the oesophagus");
        QVERIFY2(descending.y() < oes.y(), "descending aorta not posterior to the oesophagus");
        Q_UNUSED(ao);
        // Spine behind both.
        QVERIFY(spine.y() < oes.y() - 25 && spine.y() < descending.y());
        // Heart long axis points anterior, left and inferior.
        const Vec3 axis = (L.lvApex - L.mitralCentre).normalized();
        QVERIFY(axis.y() > 0.3 && axis.x() < -0.2 && axis.z() < -0.1);
        // Aortic valve anterior and superior of the mitral valve.
        QVERIFY(L.aorticValveCentre.y() > L.mitralCentre.y() && L.aorticValveCentre.z() > L.mitralCentre.z());
        // LAA off the LA's anterolateral wall: left of and anterior to the LA centre.
        QVERIFY(L.laaOrifice.x() < L.laCentre.x() - 10 && L.laaOrifice.y() > L.laCentre.y());
        QVERIFY(L.laaTip.y() > L.laCentre.y());
        // Lungs on both sides.
        const Vec3 lungL = centroidInSlab(v, labels::kLungLeft, z - 20, z + 20);
        const Vec3 lungR = centroidInSlab(v, labels::kLungRight, z - 20, z + 20);
        QVERIFY(lungL.x() < -40 && lungR.x() > 40);
        // Tricuspid valve to the patient's right of the mitral valve.
        QVERIFY(L.tricuspidCentre.x() > L.mitralCentre.x() + 10);
    }

    // The LVOT is the LV's up to the aortic annulus, the aorta begins there: no "aorta" below the
    // valve, where label checks and colour Doppler read the outflow tract, and the LV's blood on
    // the root's axis in the LVOT's top.
    void theAortaBeginsAtTheAorticAnnulus_data() { sizesArePhysiological_data(); }
    void theAortaBeginsAtTheAorticAnnulus() {
        QFETCH(int, seed);
        constexpr double kLvotTopMm = 12.0;
        const Phantom ph = PhantomGenerator(uint64_t(seed)).generate();
        const Landmarks& L = ph.landmarks;
        const Vec3 axis = L.aorticRootAxis.normalized();
        const Vec3 side = axis.cross(Vec3::UnitZ()).normalized(), other = axis.cross(side);
        const double innerMm = ph.parameters.aorticAnnulusRadiusMm - 2.0;
        int aortaBelow = 0, lvOnAxis = 0, aortaAbove = 0, onAxis = 0;  // onAxis: points that should be LV
        for (double belowMm = 3.0; belowMm <= 20.0; belowMm += 1.0)
            for (double a = 0; a < 360; a += 30)
                for (const double rho : {0.0, 0.5 * innerMm, innerMm}) {
                    const double t = a * M_PI / 180;
                    const Vec3 p = L.aorticValveCentre - belowMm * axis + rho * (std::cos(t) * side + std::sin(t) * other);
                    aortaBelow += ph.volume.atWorld(p) == labels::kAorta;
                    if (rho != 0 || a != 0 || belowMm > kLvotTopMm) continue;
                    // Blood of the LV on the axis of the LVOT's top; the open anterior mitral
                    // leaflet may lie in it in diastole.
                    const uint8_t l = ph.volume.atWorld(p);
                    onAxis += belowMm <= 5.0 || l != labels::kValveMitral;
                    lvOnAxis += l == labels::kVentricleLeft;
                }
        for (double aboveMm = 6.0; aboveMm <= 12.0; aboveMm += 1.0)  // above the cusps' coaptation
            aortaAbove += ph.volume.atWorld(L.aorticValveCentre + aboveMm * axis) == labels::kAorta;
        QVERIFY2(aortaBelow == 0, qPrintable(QString("%1 points below the aortic annulus are labelled aorta").arg(aortaBelow)));
        QVERIFY2(lvOnAxis == onAxis, qPrintable(QString("LV on %1 of %2 points of the LVOT's axis").arg(lvOnAxis).arg(onAxis)));
        QCOMPARE(aortaAbove, 7);
    }

    void patientsDiffer() {
        const Phantom a = PhantomGenerator(10).generate(), b = PhantomGenerator(11).generate();
        QVERIFY(std::abs(a.parameters.lvLengthMm - b.parameters.lvLengthMm) > 1e-6);
        QVERIFY((a.landmarks.lvApex - b.landmarks.lvApex).norm() > 1.0);
        QVERIFY(std::abs(a.parameters.laaBendDeg - b.parameters.laaBendDeg) > 1e-6);
    }

    void laaCohortLabelsTheAppendage() {
        auto cohort = Cohort::byName("laa");
        QCOMPARE(int(cohort->split(Split::Train).size()), 21);
        QCOMPARE(int(cohort->split(Split::Test).size()), 5);
        const Phantom ph = cohort->phantom(cohort->entries().front().id);
        QVERIFY(volumeMl(ph.volume, labels::kAtrialAppendageLeft) > 1.0);
    }

    void defaultCohortHasThePaperSplit() {
        auto cohort = Cohort::byName("default");
        QCOMPARE(int(cohort->entries().size()), 929);
        QCOMPARE(int(cohort->split(Split::Train).size()), 653);
        QCOMPARE(int(cohort->split(Split::Validation).size()), 136);
        QCOMPARE(int(cohort->split(Split::Test).size()), 140);
        // Stable IDs and seeds: a second instance agrees.
        auto again = Cohort::byName("default");
        QCOMPARE(again->entry("P123").seed, cohort->entry("P123").seed);
        QCOMPARE(int(again->entry("P123").split), int(cohort->entry("P123").split));
        QVERIFY_THROWS_EXCEPTION(Error, cohort->entry("P99999"));
    }

    void patientFitsTheBudget() {
        auto cohort = Cohort::byName("default");
        PatientPtr p = cohort->patient(cohort->defaultPatientId());
        QVERIFY(p->memoryBytes() < 100u * 1000 * 1000);
        QVERIFY(p->triangleCount() > 10000);
        QVERIFY(p->oesophagus().lengthMm() > 150);
        QVERIFY(p->oesophagus().lumenRadiusMm() >= 6 && p->oesophagus().lumenRadiusMm() <= 10);
        // One mesh per structure present (beyond soft tissue).
        for (const auto& m : p->meshes()) QVERIFY(p->hasStructure(m.label));
        // The cache returns the same instance.
        QCOMPARE(cohort->patient(cohort->defaultPatientId()).get(), p.get());
    }

    void derivedLandmarksMatchConstruction() {
        const Phantom ph = PhantomGenerator(5).generate();
        const Landmarks d = deriveLandmarks(ph.volume);
        QVERIFY((d.lvApex - ph.landmarks.lvApex).norm() < 8);
        QVERIFY((d.mitralCentre - ph.landmarks.mitralCentre).norm() < 8);
        QVERIFY((d.aorticValveCentre - ph.landmarks.aorticValveCentre).norm() < 8);
        QVERIFY((d.tricuspidCentre - ph.landmarks.tricuspidCentre).norm() < 8);
        QVERIFY(d.aorticRootAxis.dot(ph.landmarks.aorticRootAxis) > 0.8);
    }
};

QTEST_APPLESS_MAIN(TestPhantom)
#include "test_phantom.moc"
