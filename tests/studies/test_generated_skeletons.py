"""studies/generated_skeletons.py: near-duplicate joints, by their relation in the tree."""

from __future__ import annotations

import numpy as np

from tests.scripts import script_module

generated_skeletons = script_module("studies", "generated_skeletons")


def test_near_duplicates_are_counted_by_the_relation_of_the_nearest_earlier_joint():
    # 0 root; 1, 2 its children; 3 child of 1; 4 child of 3; 5 child of 2
    parents = np.array([-1, 0, 0, 1, 3, 2])
    joints = np.array(
        [
            [0.0, 0.0, 0.0],
            [0.01, 0.0, 0.0],  # on its parent (0)
            [1.0, 0.0, 0.0],
            [1.0, 0.01, 0.0],  # nearest earlier: 2, not in its line (other)
            [0.0, 0.0, 0.01],  # nearest earlier: 0, its great-grandparent (other); 1 is 0.014 away
            [5.0, 0.0, 0.0],  # far from all
        ]
    )
    found = generated_skeletons.near_duplicates(joints, parents, radius=0.05)
    assert found == {"parent": 1, "other": 2}
    assert generated_skeletons.near_duplicates(joints, parents, radius=0.005) == {}
    # dropping the joints on another branch's joint keeps the one on its parent
    kept = generated_skeletons.without_other_duplicates(joints, parents, radius=0.05)
    np.testing.assert_array_equal(kept, joints[[0, 1, 2, 5]])
    np.testing.assert_array_equal(generated_skeletons.without_other_duplicates(joints, parents, 0.0), joints)


def test_relation_names_siblings_and_grandparents():
    parents = np.array([-1, 0, 0, 1])
    assert generated_skeletons.relation(parents, 2, 1) == "sibling"
    assert generated_skeletons.relation(parents, 3, 0) == "grandparent"
    assert generated_skeletons.relation(parents, 3, 2) == "other"
