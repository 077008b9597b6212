"""Draw a trained Q-IGMN agent as the paper's mountain-car figure.

The background is the greedy action over a 2-D slice of the state space (the
other state dims held at ``--fixed``, default the prior-weighted mean of the
components); on top, each component's 2-sigma ellipse of its marginal over the
two dims, coloured by the action its mean Q-values prefer.

    python benchmarks/plot_policy.py logs/qigmn/MountainCar-v0_1/MountainCar-v0.zip -o docs/img/policy_mc.png
    python benchmarks/plot_policy.py model.zip --dims 2 3 --names theta theta_dot
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402

from sb3_qigmn import IGMN, QIGMN, IGMNPlanner  # noqa: E402
from sb3_qigmn.common import StackAlgorithm  # noqa: E402


def _slice_ranges(model: StackAlgorithm, dims: list[int]) -> list[tuple[float, float]]:
    """Plot range per dim: finite space bounds, else the components' means +- 3 sigma."""
    low = model.observation_space.low.reshape(-1)
    high = model.observation_space.high.reshape(-1)
    igmn = model.igmn  # a planner's box is bounded, so only a Q-IGMN reaches the else branch
    ranges = []
    for d in dims:
        if np.isfinite(low[d]) and np.isfinite(high[d]) and high[d] - low[d] < 1e6:
            ranges.append((float(low[d]), float(high[d])))
        else:
            sd = np.sqrt(np.linalg.inv(igmn.precisions_)[:, d, d])
            ranges.append((float((igmn.means_[:, d] - 3 * sd).min()), float((igmn.means_[:, d] + 3 * sd).max())))
    return ranges


def plot_policy(
    model: StackAlgorithm,
    dims: list[int],
    out: Path,
    fixed: np.ndarray | None = None,
    names: list[str] | None = None,
    resolution: int = 200,
) -> Path:
    igmn = getattr(model, "igmn", None)  # an IGMNPlanner has none: its policy is drawn, without components
    state_dim, n_actions = model.policy.state_dim, model.policy.n_actions
    if fixed is None and igmn is not None:
        fixed = igmn.priors_ @ igmn.means_[:, :state_dim]
    elif fixed is None:  # a planner's box is bounded: its centre
        fixed = (model.observation_space.low.reshape(-1) + model.observation_space.high.reshape(-1)) / 2.0
    (x0, x1), (y0, y1) = _slice_ranges(model, dims)
    xs, ys = np.linspace(x0, x1, resolution), np.linspace(y0, y1, resolution)
    gx, gy = np.meshgrid(xs, ys)
    states = np.tile(fixed, (gx.size, 1))
    states[:, dims[0]], states[:, dims[1]] = gx.ravel(), gy.ravel()
    greedy = np.argmax(model.policy.q_values(states), axis=1).reshape(gx.shape)

    colors = plt.get_cmap("tab10").colors[:n_actions]
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.imshow(
        greedy,
        origin="lower",
        extent=(x0, x1, y0, y1),
        aspect="auto",
        cmap=ListedColormap(colors),
        alpha=0.35,
        vmin=-0.5,
        vmax=n_actions - 0.5,
        interpolation="nearest",
    )
    if igmn is not None:
        _draw_components(ax, igmn, dims, state_dim, colors)
        title = f"greedy action and {igmn.n_components_} components (colour: preferred action)"
    else:
        title = f"greedy action of the planner ({model.n_components_} dynamics components, not drawn)"
    labels = names or [f"state[{d}]" for d in dims]
    ax.set(xlim=(x0, x1), ylim=(y0, y1), xlabel=labels[0], ylabel=labels[1], title=title)
    handles = [plt.Line2D([], [], color=c, lw=6, alpha=0.6, label=f"action {a}") for a, c in enumerate(colors)]
    ax.legend(handles=handles, fontsize=8, loc="upper right")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _draw_components(ax: plt.Axes, igmn: IGMN, dims: list[int], state_dim: int, colors: tuple) -> None:
    """Each component's 2-sigma ellipse over the two dims, coloured by the action its mean Q prefers."""
    cov = np.linalg.inv(igmn.precisions_)[:, dims][:, :, dims]  # marginal over the two dims
    for k in range(igmn.n_components_):  # drawing, not learning: one patch per component
        eigval, eigvec = np.linalg.eigh(cov[k])
        angle = np.degrees(np.arctan2(eigvec[1, 1], eigvec[0, 1]))
        width, height = 4 * np.sqrt(np.maximum(eigval[::-1], 0))  # 2 sigma each side
        preferred = int(np.argmax(igmn.means_[k, state_dim:]))
        ax.add_patch(
            Ellipse(igmn.means_[k, dims], width, height, angle=angle, fill=False, lw=1.2, color=colors[preferred])
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model", help="a saved QIGMN or IGMNPlanner .zip")
    parser.add_argument("--dims", type=int, nargs=2, default=[0, 1], help="the two state dims of the slice")
    parser.add_argument(
        "--fixed", type=float, nargs="+", help="values of all state dims (the slice dims are overwritten)"
    )
    parser.add_argument("--names", nargs=2, help="axis labels")
    parser.add_argument("-o", "--out", default="policy.png")
    parser.add_argument(
        "--algo", choices=["qigmn", "igmn_planner"], help="the model's algorithm (default: from the zoo log path)"
    )
    args = parser.parse_args()
    algo = args.algo or ("igmn_planner" if "igmn_planner" in Path(args.model).parts else "qigmn")
    model = (IGMNPlanner if algo == "igmn_planner" else QIGMN).load(args.model)
    fixed = None if args.fixed is None else np.asarray(args.fixed, dtype=float)
    print(plot_policy(model, args.dims, Path(args.out), fixed, args.names))


if __name__ == "__main__":
    main()
