"""How well can a linear policy do on MountainCar-v0? A ceiling for the one-episode tries.

The one-episode tries that carry CartPole and Acrobot (docs/tuning.md) search over the random linear
policies of the prior, and a one-component IGMN's Q is affine in the state too (its Gaussian
conditional), so on MountainCar-v0 they can at best find the best affine policy. This script measures
that ceiling, with no learning at all: over the space-normalized state ``z = (s - centre) / range``,
the two-action policy "push right if ``sin(angle) z_pos + cos(angle) z_vel + bias > 0``, else push
left" (angle 0, bias 0 is "push the way the car moves"), on a grid of angles and biases, each scored
by its mean return over the same ``--episodes`` start states; then the best grid point again on as many
fresh start states, which is its unbiased score. Gym's threshold is a 100-episode mean of -110.

    python benchmarks/linear_ceiling.py                      # 37 angles x 25 biases, 30 + 30 episodes
    python benchmarks/linear_ceiling.py --angles 73 --biases 41 --episodes 100
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

from sb3_qigmn.evaluation import SOLVE_THRESHOLDS

ENV_ID = "MountainCar-v0"


def mean_return(env: gym.Env, theta: np.ndarray, seeds: range) -> float:
    """Mean return of the policy ``theta = (w_pos, w_vel, bias)`` over one episode per reset seed.

    :param theta: shape (3,), over the normalized state (2,) plus a bias
    """
    low, high = env.observation_space.low.astype(np.float64), env.observation_space.high.astype(np.float64)
    centre, scale = (low + high) / 2, high - low
    returns = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            z = (obs - centre) / scale
            action = 2 if theta[0] * z[0] + theta[1] * z[1] + theta[2] > 0 else 0
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--angles", type=int, default=37, help="grid points in angle over [-pi/2, pi/2]")
    parser.add_argument("--biases", type=int, default=25, help="grid points in bias over [-0.3, 0.3]")
    parser.add_argument("--episodes", type=int, default=30, help="start states per grid point, and again fresh")
    args = parser.parse_args()
    env = gym.make(ENV_ID)
    tuning, fresh = range(5000, 5000 + args.episodes), range(9000, 9000 + args.episodes)
    scores = []
    for angle in np.linspace(-np.pi / 2, np.pi / 2, args.angles):
        for bias in np.linspace(-0.3, 0.3, args.biases):
            theta = np.array([np.sin(angle), np.cos(angle), bias])
            scores.append((mean_return(env, theta, tuning), angle, bias))
    scores.sort(reverse=True)
    print(f"{ENV_ID}, threshold {SOLVE_THRESHOLDS[ENV_ID]}: {len(scores)} affine two-action policies")
    print(f"  'push the way the car moves' (angle 0, bias 0): {mean_return(env, np.array([0.0, 1.0, 0.0]), fresh):.1f}")
    for score, angle, bias in scores[:5]:
        print(f"  angle {angle:+.3f}, bias {bias:+.3f}: {score:.1f} over the grid's start states")
    best = np.array([np.sin(scores[0][1]), np.cos(scores[0][1]), scores[0][2]])
    print(f"  the best grid point on {args.episodes} fresh start states: {mean_return(env, best, fresh):.1f}")


if __name__ == "__main__":
    main()
