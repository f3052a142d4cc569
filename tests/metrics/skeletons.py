"""Small skeletons shared by the metric tests."""

import numpy as np
import torch

# A T-shaped skeleton in the xy-plane, metric frame: root at the origin, a spine of two bones up
# the y axis and one arm along x from the middle joint. Every bone is 0.1 long: 21 samples.
T_JOINTS = np.array([[0.0, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.2, 0.0], [0.1, 0.1, 0.0]])
T_PARENTS = np.array([-1, 0, 1, 1])


def random_shape(generator: torch.Generator, num_pred: int, num_gt: int):
    """One random (pred joints, pred parents, gt joints, gt parents, tolerance) shape."""

    def tree(k):
        parents = [int(torch.randint(0, i, (1,), generator=generator)) for i in range(1, k)]
        parents = torch.tensor([-1] + parents)
        return torch.rand(k, 3, generator=generator) - 0.5, parents

    pj, pp = tree(num_pred) if num_pred else (torch.zeros(0, 3), torch.zeros(0, dtype=torch.long))
    gj, gp = tree(num_gt)
    tolerance = 0.05 + 0.1 * torch.rand(num_gt, generator=generator)
    return pj, pp, gj, gp, tolerance


def random_weights(generator: torch.Generator, num_vertices: int, num_joints: int):
    """Softmax-like predicted weights and sparse GT weights (rows sum to 1; one invalid row)."""
    pred = torch.softmax(3 * torch.randn(num_vertices, num_joints, generator=generator), dim=1)
    gt = torch.rand(num_vertices, num_joints, generator=generator)
    gt = gt * (gt > 0.6)
    gt[:, 0] += 0.01
    gt = gt / gt.sum(1, keepdim=True)
    gt[0] *= 0.5  # its weights sum to 0.5: not scored
    return pred, gt
