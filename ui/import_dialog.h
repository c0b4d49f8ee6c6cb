#pragma once
// "Label map…": what a user has for a patient of their own — this project's label map, the
// output folders of TotalSegmentator's tasks, or a multilabel map with its class map — and,
// optionally, the CT it was segmented from.

#include "anatomy/segmentation_import.h"

#include <QDialog>

class QComboBox;
class QLineEdit;

namespace teesim::ui {

class ImportDialog : public QDialog {
    Q_OBJECT
public:
    explicit ImportDialog(QWidget* parent = nullptr);
    // What the user chose (paths comma-separated in the dialog, as on the command line).
    anatomy::ImportOptions options() const;

private:
    QLineEdit* m_paths;
    QComboBox* m_classMap;
    QLineEdit* m_classMapFile;
    QLineEdit* m_ct;
};

} // namespace teesim::ui
