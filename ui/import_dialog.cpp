#include "ui/import_dialog.h"

#include <QComboBox>
#include <QDialogButtonBox>
#include <QFileDialog>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QLabel>
#include <QLineEdit>
#include <QPushButton>
#include <QVBoxLayout>

namespace teesim::ui {

namespace {

void appendPath(QLineEdit* edit, const QString& path) {
    if (path.isEmpty()) return;
    const QString text = edit->text().trimmed();
    edit->setText(text.isEmpty() ? path : text + "," + path);
}

} // namespace

ImportDialog::ImportDialog(QWidget* parent) : QDialog(parent) {
    setWindowTitle(QStringLiteral("Open a patient of your own"));
    auto* layout = new QVBoxLayout(this);
    auto* help = new QLabel(QStringLiteral(
                                "A label map written by this trainer (tee-cli cohort export), or TotalSegmentator's output "
                                "folders for a chest CT: the <i>total</i> task (oesophagus, great vessels, lungs) and the "
                                "<i>heartchambers_highres</i> task (the chambers). A multilabel file needs its class map."),
                            this);
    help->setWordWrap(true);
    layout->addWidget(help);

    auto* form = new QFormLayout;
    auto* pathsRow = new QHBoxLayout;
    m_paths = new QLineEdit(this);
    m_paths->setObjectName("import_paths");
    m_paths->setPlaceholderText(QStringLiteral("seg_total,seg_heart  or  patient.nii.gz"));
    auto* file = new QPushButton(QStringLiteral("File…"), this);
    auto* folder = new QPushButton(QStringLiteral("Folder…"), this);
    pathsRow->addWidget(m_paths, 1);
    pathsRow->addWidget(file);
    pathsRow->addWidget(folder);
    form->addRow(QStringLiteral("Label map or mask folders"), pathsRow);
    connect(file, &QPushButton::clicked, this, [this] {
        appendPath(m_paths, QFileDialog::getOpenFileName(this, QStringLiteral("Label map"), QString(),
                                                         QStringLiteral("NIfTI (*.nii *.nii.gz)")));
    });
    connect(folder, &QPushButton::clicked, this, [this] {
        appendPath(m_paths, QFileDialog::getExistingDirectory(this, QStringLiteral("TotalSegmentator output folder")));
    });

    auto* mapRow = new QHBoxLayout;
    m_classMap = new QComboBox(this);
    m_classMap->setObjectName("import_class_map");
    m_classMap->addItem(QStringLiteral("This trainer's labels / mask folders"), QString());
    m_classMap->addItem(QStringLiteral("TotalSegmentator total"), QStringLiteral("total"));
    m_classMap->addItem(QStringLiteral("TotalSegmentator heartchambers_highres"), QStringLiteral("heartchambers_highres"));
    m_classMap->addItem(QStringLiteral("JSON class map…"), QStringLiteral("json"));
    m_classMapFile = new QLineEdit(this);
    m_classMapFile->setPlaceholderText(QStringLiteral("{\"1\": \"heart\", …}"));
    m_classMapFile->setEnabled(false);
    auto* mapFile = new QPushButton(QStringLiteral("…"), this);
    mapFile->setEnabled(false);
    mapRow->addWidget(m_classMap, 1);
    mapRow->addWidget(m_classMapFile, 1);
    mapRow->addWidget(mapFile);
    form->addRow(QStringLiteral("Class map (multilabel file)"), mapRow);
    connect(m_classMap, &QComboBox::currentIndexChanged, this, [this, mapFile](int) {
        const bool json = m_classMap->currentData().toString() == "json";
        m_classMapFile->setEnabled(json);
        mapFile->setEnabled(json);
    });
    connect(mapFile, &QPushButton::clicked, this, [this] {
        const QString p = QFileDialog::getOpenFileName(this, QStringLiteral("Class map"), QString(), QStringLiteral("JSON (*.json)"));
        if (!p.isEmpty()) m_classMapFile->setText(p);
    });

    auto* ctRow = new QHBoxLayout;
    m_ct = new QLineEdit(this);
    m_ct->setObjectName("import_ct");
    m_ct->setPlaceholderText(QStringLiteral("optional: the CT (.nii.gz, or its DICOM folder); calcium and tissue density show in the echo"));
    auto* ct = new QPushButton(QStringLiteral("File…"), this);
    auto* dicom = new QPushButton(QStringLiteral("DICOM folder…"), this);
    ctRow->addWidget(m_ct, 1);
    ctRow->addWidget(ct);
    ctRow->addWidget(dicom);
    connect(dicom, &QPushButton::clicked, this, [this] {
        const QString p = QFileDialog::getExistingDirectory(this, QStringLiteral("CT series (one DICOM file per slice)"));
        if (!p.isEmpty()) m_ct->setText(p);
    });
    form->addRow(QStringLiteral("CT"), ctRow);
    connect(ct, &QPushButton::clicked, this, [this] {
        const QString p = QFileDialog::getOpenFileName(this, QStringLiteral("CT volume"), QString(), QStringLiteral("NIfTI (*.nii *.nii.gz)"));
        if (!p.isEmpty()) m_ct->setText(p);
    });
    layout->addLayout(form);

    auto* buttons = new QDialogButtonBox(QDialogButtonBox::Open | QDialogButtonBox::Cancel, this);
    connect(buttons, &QDialogButtonBox::accepted, this, &QDialog::accept);
    connect(buttons, &QDialogButtonBox::rejected, this, &QDialog::reject);
    layout->addWidget(buttons);
    resize(720, sizeHint().height());
}

anatomy::ImportOptions ImportDialog::options() const {
    anatomy::ImportOptions o;
    for (const QString& p : m_paths->text().split(',', Qt::SkipEmptyParts)) o.paths.push_back(p.trimmed().toStdString());
    const QString map = m_classMap->currentData().toString();
    o.labels = map == "json" ? m_classMapFile->text().trimmed().toStdString() : map.toStdString();
    o.ctPath = m_ct->text().trimmed().toStdString();
    return o;
}

} // namespace teesim::ui
