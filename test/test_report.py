from collision_learner.evaluation.report import (
    Best,
    best_within,
    first_perfect_iteration,
    table_one,
    table_one_markdown,
)


def record(iteration, precision, recall, accuracy, misclassified):
    return {"iteration": iteration, "metrics": {"precision": precision, "recall": recall, "accuracy": accuracy,
                                                "misclassified": misclassified}}


RECORDS = [record(1, 0.5, 0.2, 0.90, 2000), record(2, 1.0, 0.8, 0.99, 200), record(3, 1.0, 0.9, 0.999, 20),
           record(4, 0.9, 1.0, 1.0, 0), record(5, 1.0, 1.0, 1.0, 0)]


def test_best_value_and_the_iteration_it_was_first_reached():
    assert best_within(RECORDS, "precision", 50) == Best(1.0, 2)
    assert best_within(RECORDS, "recall", 50) == Best(1.0, 4)
    assert best_within(RECORDS, "accuracy", 3) == Best(0.999, 3)          # later iterations do not count
    assert best_within(RECORDS, "misclassified", 50, lowest=True) == Best(0, 4)
    assert best_within([], "accuracy", 50) == Best(0, 0)
    assert first_perfect_iteration(RECORDS) == 4 and first_perfect_iteration(RECORDS[:3]) is None


def test_markdown_table_prints_percentages_and_iterations_next_to_the_paper():
    markdown = table_one_markdown(table_one([{"collisions": RECORDS}, {"collisions": RECORDS[:2]}], 50), 50)
    assert "| Precision (iter #) | 100.00% (2) | 100.00% (2) |" in markdown
    assert "| Accuracy (iter #) | 100.00% (4) | 99.00% (2) |" in markdown
    assert "| Fewest misclassified of the test set (iter #) | 0 (4) | 200 (2) |" in markdown
    assert "| Accuracy (iter #) | 99.86% (36) | 99.99% (44) | 99.90% (46) |" in markdown   # the paper's row
