"""How well can a linear policy do on MountainCar-v0? A ceiling for the one-episode tries.

The one-episode tries that carry CartPole and Acrobot (docs/tuning.md) search over the random linear
policies of the prior, and a one-component IGMN's Q is affine in the state too (its Gaussian
conditional), so on MountainCar-v0 they can at best find the best affine policy. This script measures
that ceiling, with no learning at all: over the space-normalized state ``z = (s - centre) / range``,
the two-action policy "push right if ``sin(angle) z_pos + cos(angle) z_vel + bias > 0``, else push
left" (angle 0, bias 0 is "push the way the car moves"), on a grid of angles and biases, each scored
by its mean return over the same ``--episodes`` start states; then the best grid point again on
``--fresh-episodes`` (1,000) fresh start states, which is its unbiased score. Gym's threshold is a
100-episode mean of -110.

The two-action grid misses what a one-component model's greedy policy can also do: the argmax of three
affine Q-values (one per action) cuts the state plane into three convex regions, one of them coasting.
``--cem`` searches that class, ``argmax_a W_a . (z_pos, z_vel, 1)`` with ``W`` (3, 3), with a
cross-entropy method (200 draws per iteration, the best 20 refit a diagonal Gaussian) scored on
``--cem-starts`` start positions by a vectorized copy of Gym's MountainCar dynamics (checked against
Gym's own env on a few draws before the search), then scores the search's mean ``W`` with Gym's env on
fresh start states. It also counts how many of 5,000 draws of ``W ~ N(0, 1)`` (the prior's kind of
draw) reach -110 over 30 start states. This is a policy search, done only to measure the class.
``--q-fit`` asks whether fitting Q lands there: per action, the least-squares affine fit of the
Monte-Carlo return-to-go of "push the way the car moves" (with epsilon-random actions), scored greedily
on 1,000 simulated starts. ``--hill-climb`` asks whether a search that learns across training episodes
could get there in time: 40 online (1+1) hill climbs over the same class, 300 episodes each, every
episode counted in Gym's 100-episode window as it would be in training. ``--prior-features`` counts how
often a random prior ``W ~ N(0, 1)`` solves on its own over other feature maps than ``--cem``'s.

    python benchmarks/linear_ceiling.py                      # 37 angles x 25 biases, 30 + 1,000 episodes
    python benchmarks/linear_ceiling.py --angles 73 --biases 41 --episodes 100
    python benchmarks/linear_ceiling.py --cem --q-fit        # and the three-action search (about 1 min more)
    python benchmarks/linear_ceiling.py --hill-climb         # and the online search (about 20 s more)
    python benchmarks/linear_ceiling.py --prior-features     # and random priors over other features (20 s)
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator

import gymnasium as gym
import numpy as np

from sb3_qigmn.evaluation import SOLVE_THRESHOLDS

ENV_ID = "MountainCar-v0"


def gym_returns(env: gym.Env, act: Callable[[np.ndarray], int], seeds: range) -> list[float]:
    """The return of one episode of ``act`` (observation (2,) to action) per reset seed, in Gym's env."""
    returns = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns


def mean_return(env: gym.Env, theta: np.ndarray, seeds: range) -> float:
    """Mean return of the policy ``theta = (w_pos, w_vel, bias)`` over one episode per reset seed.

    :param theta: shape (3,), over the normalized state (2,) plus a bias
    """
    low, high = env.observation_space.low.astype(np.float64), env.observation_space.high.astype(np.float64)
    centre, scale = (low + high) / 2, high - low

    def act(obs: np.ndarray) -> int:
        z = (obs - centre) / scale
        return 2 if theta[0] * z[0] + theta[1] * z[1] + theta[2] > 0 else 0

    return float(np.mean(gym_returns(env, act, seeds)))


def _features(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """``(z_pos, z_vel, 1)`` over the space's ranges; shape (..., 3) for positions/velocities (...)."""
    return np.stack([(position + 0.3) / 1.8, velocity / 0.14, np.ones_like(position)], axis=-1)


def _step(position: np.ndarray, velocity: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One step of Gym's MountainCar-v0 equations, elementwise over arrays of any (equal) shape."""
    velocity = np.clip(velocity + (action - 1) * 0.001 - 0.0025 * np.cos(3 * position), -0.07, 0.07)
    position = np.clip(position + velocity, -1.2, 0.6)
    velocity = np.where((position <= -1.2) & (velocity < 0), 0.0, velocity)  # the left wall stops the car
    return position, velocity


Policy = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _simulate(policy: Policy, start: np.ndarray) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Run episodes side by side from positions ``start`` (any shape; velocity 0, as in Gym).

    Yields ``(position, velocity, action, alive)`` for each of Gym's 200 steps (its TimeLimit), each of
    ``start``'s shape; ``alive`` is False once an episode has reached the goal, and its car stays put.
    """
    position, velocity = start, np.zeros_like(start)
    done = np.zeros(start.shape, dtype=bool)
    for _ in range(200):
        action = policy(position, velocity)
        yield position, velocity, action, ~done
        new_position, new_velocity = _step(position, velocity, action)
        position = np.where(done, position, new_position)
        velocity = np.where(done, velocity, new_velocity)
        done |= (position >= 0.5) & (velocity >= 0)


Features = Callable[[np.ndarray, np.ndarray], np.ndarray]


def simulated_returns(weights: np.ndarray, starts: np.ndarray, features: Features = _features) -> np.ndarray:
    """Returns of ``argmax_a W_a . features`` per draw and start, by Gym's MountainCar-v0 equations.

    :param weights: shape (n_draws, 3, n_features), (action, feature)
    :param starts: start positions, shape (n_starts,) shared by every draw, or (n_draws, n_starts) per draw;
        every start has velocity 0, as in Gym
    :param features: (positions, velocities) of any shape -> features, that shape plus (n_features,)
    :return: shape (n_draws, n_starts)
    """

    def greedy(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        # Gym hands the policy float32 observations: round as it does, so the copy matches step for step.
        z = features(position.astype(np.float32).astype(np.float64), velocity.astype(np.float32).astype(np.float64))
        return np.einsum("daf,dsf->dsa", weights, z).argmax(axis=-1)

    returns = np.zeros((len(weights), len(starts)))
    for _, _, _, alive in _simulate(greedy, np.broadcast_to(starts, (len(weights), starts.shape[-1]))):
        returns -= alive
    return returns


def gym_return(env: gym.Env, weights: np.ndarray, seeds: range) -> tuple[float, list[float]]:
    """Mean return (and the starts' returns) of ``argmax_a W_a . features`` in Gym's own env.

    :param weights: shape (3, 3), (action, feature)
    """
    returns = gym_returns(
        env, lambda obs: int(np.argmax(weights @ _features(np.float64(obs[0]), np.float64(obs[1])))), seeds
    )
    return float(np.mean(returns)), returns


def check_dynamics(env: gym.Env, rng: np.random.Generator) -> None:
    """Assert that the vectorized copy of the dynamics scores 4 random ``W`` like Gym's env, start for start."""
    for w in rng.standard_normal((4, 3, 3)):
        seeds = range(7000, 7005)
        starts = np.array([env.reset(seed=s)[0][0] for s in seeds], dtype=np.float64)
        assert simulated_returns(w[None], starts)[0].tolist() == gym_return(env, w, seeds)[1], "dynamics differ"


def cem_search(env: gym.Env, n_starts: int, iterations: int, fresh: range) -> None:
    """Print the three-action class's search and the prior-like draws' hit rate (see the module doc)."""
    rng = np.random.default_rng(0)
    check_dynamics(env, rng)
    starts = rng.uniform(-0.6, -0.4, n_starts)
    mean, std = np.zeros((3, 3)), np.ones((3, 3))
    for it in range(iterations):
        draws = mean + std * rng.standard_normal((200, 3, 3))
        scores = simulated_returns(draws, starts).mean(axis=1)
        elite = draws[np.argsort(scores)[-20:]]
        mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.02  # the floor keeps the search from collapsing
        if (it + 1) % 10 == 0:
            print(f"  cem iteration {it + 1}: best {scores.max():.1f}, elite mean {np.sort(scores)[-20:].mean():.1f}")
    print(
        f"  three-action affine, the search's mean W on {len(fresh)} fresh start states (Gym's env): "
        f"{gym_return(env, mean, fresh)[0]:.1f}"
    )
    draws = rng.standard_normal((5000, 3, 3))
    scores = simulated_returns(draws, rng.uniform(-0.6, -0.4, 30)).mean(axis=1)
    print(
        f"  5,000 draws W ~ N(0, 1): {(scores >= -110).sum()} reach -110 over 30 starts "
        f"({(scores >= -115).sum()} reach -115), the best {scores.max():.1f}"
    )


def q_fit(starts: np.ndarray, n_episodes: int = 200) -> None:
    """Print the greedy score of the least-squares affine fit of Q to a good policy's own returns.

    The best a one-component model's Q-learning could hope for: per action, regress the Monte-Carlo
    return-to-go on ``(z_pos, z_vel, 1)`` over episodes of "push the way the car moves" with
    epsilon-random actions, then score ``argmax_a`` of the fit.
    """
    rng = np.random.default_rng(1)
    for gamma in (0.99, 1.0):
        for eps in (0.1, 0.3, 0.6):

            def behaviour(position: np.ndarray, velocity: np.ndarray, eps: float = eps) -> np.ndarray:
                greedy = np.where(velocity >= 0, 2, 0)  # push the way the car moves
                return np.where(rng.random(n_episodes) < eps, rng.integers(0, 3, n_episodes), greedy)

            states, actions, alive = [], [], []
            for position, velocity, action, alive_now in _simulate(behaviour, rng.uniform(-0.6, -0.4, n_episodes)):
                states.append(_features(position, velocity))
                actions.append(action)
                alive.append(alive_now)
            alive_t = np.array(alive)  # (200, n_episodes)
            to_go = np.cumsum(alive_t[::-1], axis=0)[::-1]  # steps left in the episode, this one included
            value = -(1 - gamma**to_go) / (1 - gamma) if gamma < 1 else -to_go.astype(np.float64)
            z, a = np.array(states), np.array(actions)
            weights = np.zeros((3, 3))
            for act in range(3):
                rows = alive_t & (a == act)
                weights[act] = np.linalg.lstsq(z[rows], value[rows], rcond=None)[0]
            score = simulated_returns(weights[None], starts).mean()
            print(
                f"  affine least-squares Q of 'push with the motion' (gamma {gamma}, epsilon {eps}): greedy {score:.1f}"
            )


PRIOR_FEATURES: dict[str, Features] = {
    "raw (position)": lambda p, v: p[..., None],
    "raw (velocity)": lambda p, v: v[..., None],
    "raw (position, velocity), the prior over the whole observation": lambda p, v: np.stack([p, v], -1),
    "raw (position, velocity, 1)": lambda p, v: np.stack([p, v, np.ones_like(p)], -1),
    "space-normalized (z_pos, z_vel)": lambda p, v: _features(p, v)[..., :2],
    "space-normalized (z_pos, z_vel, 1), the --cem class": _features,
    # Centred on the valley floor (pos = -pi/6, where the hill's slope is 0), each dim over its half-range:
    # the physics' own origin, picked by hand, as prior_features picks Acrobot's dim.
    "valley-centred (pos + pi/6, vel / 0.07)": lambda p, v: np.stack([p + np.pi / 6, v / 0.07], -1),
}


def prior_hit_rates(n_draws: int = 3000) -> None:
    """Print, per feature map, how many of ``n_draws`` random priors ``W ~ N(0, 1)`` solve on their own.

    The one-episode tries can only find what the prior draws: ``argmax_a W_a . features``, scored on 30
    start states, without learning. Reaching the issue's median of 10 episodes would need several
    percent of draws at -110.
    """
    rng = np.random.default_rng(4)
    starts = rng.uniform(-0.6, -0.4, 30)
    for name, features in PRIOR_FEATURES.items():
        n_features = features(np.zeros(1), np.zeros(1)).shape[-1]
        scores = simulated_returns(rng.standard_normal((n_draws, 3, n_features)), starts, features).mean(axis=1)
        print(
            f"  prior over {name}: {(scores >= -110).sum()}/{n_draws} draws reach -110 over 30 starts, "
            f"{(scores >= -115).sum()} reach -115, {(scores > -200).sum()} reach the goal from some start; "
            f"the best {scores.max():.1f}"
        )


def hill_climb(env: gym.Env, n_runs: int = 40, n_episodes: int = 300) -> None:
    """Print how an online (1+1) hill climb over the three-action affine class fares in 300 episodes.

    The policy search that the one-episode tries would become if each try perturbed the best ``W`` so
    far instead of drawing a fresh one: each run starts from ``W ~ N(0, 1)``, plays every candidate
    ``W + sigma N(0, 1)`` for ``k`` training episodes (a fresh start each, as in training), and keeps it
    if its mean is at least the incumbent's (ties kept, so the search can walk the -200 plateau). Every
    episode counts towards Gym's 100-episode window, as it would in training.
    """
    rng = np.random.default_rng(3)
    check_dynamics(env, rng)
    for sigma in (0.1, 0.3, 1.0):
        for k in (1, 5):
            best = rng.standard_normal((n_runs, 3, 3))
            candidate, score = best.copy(), np.full(n_runs, -np.inf)
            returns = np.zeros((n_runs, n_episodes))
            for episode in range(n_episodes):
                starts = rng.uniform(-0.6, -0.4, (n_runs, 1))
                returns[:, episode] = simulated_returns(candidate, starts)[:, 0]
                if (episode + 1) % k:
                    continue
                mean = returns[:, episode + 1 - k : episode + 1].mean(axis=1)
                keep = mean >= score
                best[keep], score[keep] = candidate[keep], mean[keep]
                candidate = best + sigma * rng.standard_normal(best.shape)
            windows = np.stack([np.convolve(r, np.ones(100) / 100, "valid") for r in returns])
            print(
                f"  hill climb, sigma {sigma}, {k} episode(s) per candidate: {(windows.max(axis=1) >= -110).sum()}/"
                f"{n_runs} runs reach a 100-episode mean of -110 within {n_episodes} episodes; the best window "
                f"{windows.max():.1f}, last-100 mean {returns[:, -100:].mean():.1f}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--angles", type=int, default=37, help="grid points in angle over [-pi/2, pi/2]")
    parser.add_argument("--biases", type=int, default=25, help="grid points in bias over [-0.3, 0.3]")
    parser.add_argument("--episodes", type=int, default=30, help="start states each grid point is scored on")
    # 30 starts were the fresh score too until a later check: "push the way the car moves" scored -116.8 on
    # seeds 9000-9029 and -130.3 on 9000-9999, so every score reported as a policy's own is over 1,000.
    parser.add_argument("--fresh-episodes", type=int, default=1000, help="fresh start states for reported scores")
    parser.add_argument("--cem", action="store_true", help="also search the three-action affine class")
    parser.add_argument("--cem-starts", type=int, default=60, help="start positions each search draw is scored on")
    parser.add_argument("--cem-iterations", type=int, default=40)
    parser.add_argument("--q-fit", action="store_true", help="also score the greedy policy of affine Q fits")
    parser.add_argument("--hill-climb", action="store_true", help="also run an online hill climb over that class")
    parser.add_argument("--prior-features", action="store_true", help="also count random priors that solve")
    args = parser.parse_args()
    env = gym.make(ENV_ID)
    tuning, fresh = range(5000, 5000 + args.episodes), range(9000, 9000 + args.fresh_episodes)
    scores = []
    for angle in np.linspace(-np.pi / 2, np.pi / 2, args.angles):
        for bias in np.linspace(-0.3, 0.3, args.biases):
            theta = np.array([np.sin(angle), np.cos(angle), bias])
            scores.append((mean_return(env, theta, tuning), angle, bias))
    scores.sort(reverse=True)
    print(f"{ENV_ID}, threshold {SOLVE_THRESHOLDS[ENV_ID]}: {len(scores)} affine two-action policies")
    pump = mean_return(env, np.array([0.0, 1.0, 0.0]), fresh)
    print(f"  'push the way the car moves' (angle 0, bias 0) on {len(fresh)} fresh start states: {pump:.1f}")
    for score, angle, bias in scores[:5]:
        print(f"  angle {angle:+.3f}, bias {bias:+.3f}: {score:.1f} over the grid's start states")
    best = np.array([np.sin(scores[0][1]), np.cos(scores[0][1]), scores[0][2]])
    print(f"  the best grid point on {len(fresh)} fresh start states: {mean_return(env, best, fresh):.1f}")
    if args.q_fit:
        q_fit(np.random.default_rng(2).uniform(-0.6, -0.4, 1000))
    if args.cem:
        cem_search(env, args.cem_starts, args.cem_iterations, fresh)
    if args.hill_climb:
        hill_climb(env)
    if args.prior_features:
        prior_hit_rates()


if __name__ == "__main__":
    main()
