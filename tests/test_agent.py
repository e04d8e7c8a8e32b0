"""STABLE agent components: equivariance over every group element, analytic checks, gradient routing."""

import dataclasses

import numpy as np
import pytest
import torch

from stable_metarl.algorithms.agent import StableAgent
from stable_metarl.algorithms.elbo_trainer import ElboTrainer
from stable_metarl.algorithms.stable import sac_batch
from stable_metarl.config import ExperimentConfig, apply_overrides
from stable_metarl.envs import Toy1D, Toy2D
from stable_metarl.inference import (
    DecodeTargets,
    MixtureEncoder,
    SymmetricPrior,
    TaskRepresentation,
    TransitionDecoder,
    categorical_kl_to_uniform,
    elbo_loss,
    gaussian_kl,
)
from stable_metarl.nn import act, equivariance_error
from stable_metarl.sac import EnsembleCritic, Policy
from stable_metarl.spaces import build_spaces
from stable_metarl.symmetry import Representation, direct_sum

CASES = {
    "toy1d-C2": (Toy1D(), 1, 4),
    "toy2d-C4": (Toy2D("C4"), 2, 8),
    "toy2d-D4": (Toy2D("D4"), 2, 8),
}


def spaces_for(case, channels=2):
    env, n, k = CASES[case]
    return build_spaces(env.symmetry, latent_dim=n, num_clusters=k, num_channels=channels, equivariant=True)


def randomise(module, scale=0.5):
    torch.manual_seed(123)
    with torch.no_grad():
        for p in module.parameters():
            if p.requires_grad:
                p.normal_(0.0, scale)


def posterior_reps(sp):
    C, O = sp.num_channels, sp.num_orbits
    return [sp.clusters.copies(C), sp.orbit_latent.copies(C * O), sp.orbit_latent.abs().copies(C * O)]


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize(
    "tie_orbits,input_layers,gradient,slope",
    [(False, 0, 0, 0), (True, 0, 0, 0), (False, 2, 0, 0), (False, 0, 3, 0), (False, 0, 3, 2)],
)
def test_encoder_equivariant(case, tie_orbits, input_layers, gradient, slope):
    sp = spaces_for(case)
    enc = MixtureEncoder(
        sp,
        16,
        tie_orbits=tie_orbits,
        input_layers=input_layers,
        reward_gradient_scale=gradient,
        reward_slope_scale=slope,
        reward_slope_min_step=0.5,
    ).double()
    randomise(enc)
    windows = torch.randn(6, 5, sp.transition.dim, dtype=torch.float64)

    def fn(w):
        post = enc(w)
        return post.probs.flatten(1), post.means.flatten(1), post.vars.flatten(1)

    assert equivariance_error(fn, [sp.transition], posterior_reps(sp), [windows]) < 1e-10
    if tie_orbits:  # every cluster of an orbit holds the group image of one mean and variance
        post = enc(windows)
        G = sp.group.order
        for j in range(sp.num_orbits):
            base_m, base_v = post.means[:, :, j * G], post.vars[:, :, j * G]
            for l in range(G):
                J = torch.tensor(sp.latent.matrices[l])
                assert torch.allclose(post.means[:, :, j * G + l], base_m @ J.T, atol=1e-12)
                assert torch.allclose(post.vars[:, :, j * G + l], base_v @ J.abs().T, atol=1e-12)


@pytest.mark.parametrize("case", CASES)
def test_prior_means_are_group_copies_of_base_means(case):
    sp = spaces_for(case)
    prior = SymmetricPrior(sp, sigma=0.7, grid_range=4.0, learn=True).double()
    randomise(prior)
    means, var = prior()
    G = sp.group.order
    for c in range(sp.num_channels):
        for j in range(sp.num_orbits):
            mu = prior.base_means[c, j].detach().numpy()
            s2 = np.exp(2 * prior.base_log_std[c, j].detach().numpy())
            for l in range(G):
                J = sp.latent.matrices[l]
                assert np.allclose(means[c, j * G + l].detach().numpy(), J @ mu, atol=1e-12)
                assert np.allclose(var[c, j * G + l].detach().numpy(), np.abs(J) @ s2, atol=1e-12)
    # regression for the reference code's sign bug (mean * -(k mod 2)): in C2 the mirror cluster
    # of a positive base mean is negative, and never zero
    if G == 2:
        fixed = SymmetricPrior(sp, sigma=1.0, grid_range=4.0, learn=False)
        m, _ = fixed()
        assert torch.all(m[:, 0::2] > 0) and torch.all(m[:, 1::2] == -m[:, 0::2])
    # the prior is a symmetric mixture: P_g (x) J_g maps it onto itself
    flat_m, flat_v = means.reshape(1, -1), var.reshape(1, -1)
    orbit = sp.orbit_latent.copies(sp.num_channels * sp.num_orbits)
    for g in range(G):
        assert torch.allclose(act(orbit, g, flat_m), flat_m, atol=1e-12)
        assert torch.allclose(act(orbit.abs(), g, flat_v), flat_v, atol=1e-12)


@pytest.mark.parametrize("case", CASES)
def test_decoder_equivariant(case):
    sp = spaces_for(case)
    dec = TransitionDecoder(sp, 16).double()
    randomise(dec)
    B = 7
    s, a = torch.randn(B, sp.state.dim, dtype=torch.float64), torch.randn(B, sp.action.dim, dtype=torch.float64)
    c = torch.nn.functional.one_hot(torch.randint(0, 2, (B,)), 2).double()
    z = torch.randn(B, sp.latent.dim, dtype=torch.float64)
    reps_in = [sp.state, sp.action, sp.channels, sp.latent]
    assert equivariance_error(dec, reps_in, [sp.state, sp.trivial], [s, a, c, z]) < 1e-10


@pytest.mark.parametrize(
    "mode",
    ["sample", "sample+confidence", "sample+slots+confidence", "sample+tempered", "belief", "grid", "grid+smoothing"],
)
@pytest.mark.parametrize("case", CASES)
def test_task_representation_equivariant(case, mode):
    sp = spaces_for(case)
    confidence, slots = "+confidence" in mode, "+slots" in mode
    smoothing = 1.0 if mode.endswith("+smoothing") else 0.0
    tr = TaskRepresentation(
        sp,
        mode.split("+")[0],
        grid_resolution=6,
        grid_range=3.0,
        grid_smoothing=smoothing,
        confidence=confidence,
        channel_slots=slots,
        component_temperature=0.3 if mode.endswith("+tempered") else 1.0,
    )
    if confidence:
        assert tr.dim == sp.num_channels + (sp.num_channels if slots else 1) * sp.latent.dim + sp.latent.dim + 1
    B, C, K, n = 5, sp.num_channels, sp.num_clusters, sp.latent.dim
    torch.manual_seed(0)
    probs = torch.softmax(torch.randn(B, C * K, dtype=torch.float64), -1)
    means = torch.randn(B, C * K * n, dtype=torch.float64)
    var = torch.rand(B, C * K * n, dtype=torch.float64) + 0.3
    from stable_metarl.inference import Posterior

    gumbel = -torch.log(-torch.log(torch.rand(B, C * K, dtype=torch.float64)))
    eps = torch.randn(B, n, dtype=torch.float64)

    def fn(p, m, v, g, e):
        post = Posterior(p.reshape(B, C, K), m.reshape(B, C, K, n), v.reshape(B, C, K, n))
        return tr(post, noise=(g, e))

    reps = posterior_reps(sp)
    err = equivariance_error(fn, [*reps, sp.clusters.copies(C), sp.latent], [tr.rep], [probs, means, var, gumbel, eps])
    assert err < 1e-10


def test_channel_slots_put_the_sample_in_its_channels_slot():
    sp = spaces_for("toy1d-C2")
    from stable_metarl.inference import Posterior

    C, K, n = sp.num_channels, sp.num_clusters, sp.latent.dim
    assert C == 2
    probs = torch.zeros(2, C, K)
    probs[0, 0, 0] = probs[1, 1, 0] = 1.0  # episode 0 in channel 0, episode 1 in channel 1
    means = torch.full((2, C, K, n), 0.7)
    post = Posterior(probs, means, torch.full((2, C, K, n), 1e-12))
    plain = TaskRepresentation(sp, "sample")(post)
    slots = TaskRepresentation(sp, "sample", channel_slots=True)(post)
    assert torch.allclose(plain[:, C:], torch.full((2, n), 0.7), atol=1e-4)
    assert torch.allclose(slots[:, C:], torch.tensor([[0.7, 0.0], [0.0, 0.7]]), atol=1e-4)
    assert torch.equal(slots[:, :C], plain[:, :C])  # the one-hot channel is unchanged


@pytest.mark.parametrize("temperature", [1.0, 0.5, 0.2])
def test_component_temperature_draws_from_the_tempered_posterior(temperature):
    """The sampled component's frequencies are p^(1/T) normalised; equal probabilities still split evenly."""
    from stable_metarl.inference import Posterior

    sp = spaces_for("toy1d-C2", channels=1)
    K, n, draws = sp.num_clusters, sp.latent.dim, 40000
    assert K >= 2 and n == 1
    probs = torch.tensor([2.5**-i for i in range(K)])
    probs = probs / probs.sum()
    tied = torch.full((K,), 1.0 / K)
    tr = TaskRepresentation(sp, "sample", component_temperature=temperature)
    torch.manual_seed(0)
    for p, want in ((probs, probs ** (1 / temperature) / (probs ** (1 / temperature)).sum()), (tied, tied)):
        # component k's mean is k: the sampled z names the component (no latent noise)
        means = torch.arange(K, dtype=torch.float32)[None, None, :, None].expand(draws, 1, K, n)
        post = Posterior(p[None, None].expand(draws, 1, K), means, torch.full((draws, 1, K, n), 1e-12))
        z = tr(post, noise=tr.sample_noise(draws))[:, 1]
        freq = torch.bincount(z.round().long(), minlength=K).double() / draws
        assert torch.allclose(freq, want.double(), atol=0.01), (freq, want)


def test_smoothed_grid_tracks_a_sharp_posterior_between_grid_points():
    """A near-delta posterior between grid points: raw rasterising gives (at best) the nearest
    bin, the smoothed grid an encoding whose centre of mass moves with the mean; neither NaN."""
    sp = spaces_for("toy1d-C2")
    from stable_metarl.inference import Posterior

    C, K, n = sp.num_channels, sp.num_clusters, sp.latent.dim
    means = torch.tensor([0.5, 0.7, 0.9, 1.1]).reshape(4, 1, 1, 1).expand(4, C, K, n)  # between points
    probs = torch.zeros(4, C, K)
    probs[:, 0, 0] = 1.0
    post = Posterior(probs, means.contiguous(), torch.full((4, C, K, n), 1e-8))
    centres = {}
    for smoothing in (0.0, 1.0):
        tr = TaskRepresentation(sp, "grid", grid_resolution=16, grid_range=6.0, grid_smoothing=smoothing)
        enc = tr(post)
        assert torch.isfinite(enc).all() and torch.allclose(enc.sum(-1), torch.ones(4))
        points = tr.grid[:, 0].repeat(C)
        centres[smoothing] = (enc * points).sum(-1)
    assert len(set(centres[0.0].round(decimals=4).tolist())) <= 2  # at most two bins for four means
    assert torch.allclose(centres[1.0], means[:, 0, 0, 0], atol=0.05)  # the smoothed centre is the mean
    assert (centres[1.0].diff() > 0.15).all()


@pytest.mark.parametrize("case", CASES)
def test_policy_and_critic_equivariant_with_negative_control(case):
    sp = spaces_for(case)
    enc_rep = direct_sum(sp.channels, sp.latent)
    pol = Policy(sp, enc_rep, 32, 2).double()
    q = EnsembleCritic(sp, enc_rep, 32, 2).double()
    randomise(pol, 0.3)
    randomise(q)
    B = 9
    s = torch.randn(B, sp.state.dim, dtype=torch.float64)
    e = torch.randn(B, enc_rep.dim, dtype=torch.float64)
    a = torch.rand(B, sp.action.dim, dtype=torch.float64) * 2 - 1
    assert equivariance_error(pol.distribution, [sp.state, enc_rep], [sp.action, sp.action.abs()], [s, e]) < 1e-10
    noise = torch.randn(B, sp.action.dim, dtype=torch.float64)

    def sample(s_, e_, n_):
        from stable_metarl.nn import tanh_gaussian_sample

        return tanh_gaussian_sample(*pol.distribution(s_, e_), noise=n_)

    assert equivariance_error(sample, [sp.state, enc_rep, sp.action], [sp.action, sp.trivial], [s, e, noise]) < 1e-10
    assert (
        equivariance_error(lambda *x: q(*x).T, [sp.state, sp.action, enc_rep], [sp.trivial.copies(2)], [s, a, e])
        < 1e-10
    )
    # a twin per task channel: the channel read from the (invariant) one-hot keeps it invariant
    per_channel = EnsembleCritic(sp, enc_rep, 32, 2, channels=sp.num_channels).double()
    randomise(per_channel)
    assert (
        equivariance_error(
            lambda *x: per_channel(*x).T, [sp.state, sp.action, enc_rep], [sp.trivial.copies(2)], [s, a, e]
        )
        < 1e-10
    )
    # negative control: a plain critic of the same inputs is not invariant
    plain = torch.nn.Sequential(
        torch.nn.Linear(sp.state.dim + sp.action.dim + enc_rep.dim, 32), torch.nn.Tanh(), torch.nn.Linear(32, 1)
    ).double()
    plain_q = lambda s_, a_, e_: plain(torch.cat([s_, a_, e_], -1))  # noqa: E731
    assert equivariance_error(plain_q, [sp.state, sp.action, enc_rep], [sp.trivial], [s, a, e]) > 1e-3


def test_gaussian_kl_matches_monte_carlo():
    torch.manual_seed(0)
    mq, vq = torch.tensor([0.3, -1.0], dtype=torch.float64), torch.tensor([0.5, 2.0], dtype=torch.float64)
    mp, vp = torch.tensor([0.0, 0.5], dtype=torch.float64), torch.tensor([1.0, 1.5], dtype=torch.float64)
    x = mq + vq.sqrt() * torch.randn(100_000, 2, dtype=torch.float64)
    logq = torch.distributions.Normal(mq, vq.sqrt()).log_prob(x).sum(-1)
    logp = torch.distributions.Normal(mp, vp.sqrt()).log_prob(x).sum(-1)
    mc = (logq - logp).mean()
    exact = gaussian_kl(mq, vq, mp, vp)
    assert abs(mc - exact) / exact < 0.01


@pytest.mark.parametrize("state_weight", [1.0, 0.25])
@pytest.mark.parametrize("symlog_rewards", [False, True])
@pytest.mark.parametrize("objective", ["elbo", "marginal", "both", "em"])
def test_elbo_equals_brute_force_sum(objective, symlog_rewards, state_weight):
    sp = spaces_for("toy1d-C2", channels=2)
    dec = TransitionDecoder(sp, 16).double()
    randomise(dec)
    torch.manual_seed(1)
    B, C, K, n, D = 3, 2, 4, 1, 4
    from stable_metarl.inference import Posterior

    post = Posterior(
        torch.softmax(torch.randn(B, C * K, dtype=torch.float64), -1).reshape(B, C, K),
        torch.randn(B, C, K, n, dtype=torch.float64),
        torch.rand(B, C, K, n, dtype=torch.float64) + 0.2,
    )
    pm, pv = torch.randn(C, K, n, dtype=torch.float64), torch.rand(C, K, n, dtype=torch.float64) + 0.5
    tg = DecodeTargets(
        torch.randn(B, D, 1, dtype=torch.float64),
        torch.randn(B, D, 1, dtype=torch.float64),
        5.0 * torch.randn(B, D, dtype=torch.float64),  # rewards beyond +-1, where symlog is far from identity
        torch.randn(B, D, 1, dtype=torch.float64),
        torch.tensor([[1, 1, 0, 1]] * B, dtype=torch.bool),
    )
    noise = torch.randn(B, C, K, n, dtype=torch.float64)
    loss, stats = elbo_loss(post, pm, pv, dec, tg, alpha_kl=0.3, beta_kl=0.7, scale=0.5, noise=noise,
                            objective=objective, symlog_rewards=symlog_rewards, state_weight=state_weight)  # fmt: skip
    r_target = torch.sign(tg.r) * torch.log(1 + tg.r.abs()) if symlog_rewards else tg.r
    total = 0.0
    for b in range(B):
        per_component = []
        for c in range(C):
            for k in range(K):
                z = post.means[b, c, k] + post.vars[b, c, k].sqrt() * noise[b, c, k]
                errs = []
                for d in range(D):
                    if not tg.mask[b, d]:
                        continue
                    onehot = torch.nn.functional.one_hot(torch.tensor(c), C).double()
                    ps, pr = dec(tg.s[b, d], tg.a[b, d], onehot, z)
                    errs.append(
                        state_weight * 0.5 * ((0.5 * (ps - tg.s_next[b, d])) ** 2).sum()
                        + 0.5 * (0.5 * (pr - r_target[b, d])) ** 2
                    )
                dec_loss = sum(errs) / len(errs)
                kl = gaussian_kl(post.means[b, c, k], post.vars[b, c, k], pm[c, k], pv[c, k])
                per_component.append((post.probs[b, c, k], dec_loss + 0.3 * kl, len(errs)))
        n_dec = per_component[0][2]
        elbo = sum(q * loss_k for q, loss_k, _ in per_component)
        # -log sum_k q_k prod_d exp(-loss_kd), per decoded transition
        marginal = -torch.log(sum(q * torch.exp(-n_dec * loss_k) for q, loss_k, _ in per_component)) / n_dec
        weights = torch.stack([q * torch.exp(-n_dec * loss_k) for q, loss_k, _ in per_component])
        resp = weights / weights.sum()
        em = sum(r * (loss_k - torch.log(q)) for r, (q, loss_k, _) in zip(resp, per_component, strict=True))
        total = total + {"elbo": elbo, "marginal": marginal, "both": marginal + elbo, "em": em}[objective]
        p = post.probs[b].flatten()
        total = total + 0.7 * (p * p.log()).sum() + 0.7 * np.log(C * K)
    assert torch.allclose(loss, total / B, atol=1e-10)
    # the logged errors are the unweighted parts of the reconstruction
    weighted = state_weight * stats["elbo/state_error"] + stats["elbo/reward_error"]
    assert abs(weighted - stats["elbo/reconstruction"]) < 1e-9 * max(1.0, stats["elbo/reconstruction"])
    assert categorical_kl_to_uniform(torch.full((1, 2, 4), 1 / 8, dtype=torch.float64)).abs().item() < 1e-12


def test_channel_balance_adds_the_usage_kl_and_spreads_a_collapsed_batch():
    """The term is w KL(u || Uniform) of the batch's channel usage u, whatever the objective; with
    one channel there is nothing to balance. On a batch whose windows all sit on channel 1, its
    gradient moves probability to channel 0 in every window."""
    from stable_metarl.inference import Posterior

    torch.manual_seed(3)
    B, C, K, n, D = 6, 2, 4, 1, 3
    dec = TransitionDecoder(spaces_for("toy1d-C2", channels=C), 16).double()
    randomise(dec)
    tg = DecodeTargets(
        *(torch.randn(B, D, *shape, dtype=torch.float64) for shape in ((1,), (1,), (), (1,))),
        torch.ones(B, D, dtype=torch.bool),
    )
    means = torch.randn(B, C, K, n, dtype=torch.float64)
    variances = torch.rand(B, C, K, n, dtype=torch.float64) + 0.2
    pm, pv = torch.zeros(C, K, n, dtype=torch.float64), torch.ones(C, K, n, dtype=torch.float64)
    logits = torch.randn(B, C, K, dtype=torch.float64)
    logits[:, 1] += 3.0  # most of every window's mass on channel 1
    logits.requires_grad_(True)
    noise = torch.randn(B, C, K, n, dtype=torch.float64)

    def loss(weight, objective="em"):
        post = Posterior(torch.softmax(logits.flatten(1), -1).reshape(B, C, K), means, variances)
        return elbo_loss(post, pm, pv, dec, tg, alpha_kl=1e-3, beta_kl=1e-3, noise=noise, objective=objective,
                         channel_balance=weight)  # fmt: skip

    usage = torch.softmax(logits.flatten(1), -1).reshape(B, C, K).sum(-1).mean(0)
    kl = (usage * usage.log()).sum() + np.log(C)
    for objective in ("em", "elbo"):
        (with_term, stats), (without, _) = loss(2.5, objective), loss(0.0, objective)
        assert torch.allclose(with_term - without, 2.5 * kl, atol=1e-12)
        assert abs(stats["elbo/channel_usage_kl"] - kl.item()) < 1e-12
    (grad,) = torch.autograd.grad(loss(1.0)[0] - loss(0.0)[0], logits)
    # descent raises channel 0's share of every window
    share0 = lambda lg: torch.softmax(lg.flatten(1), -1).reshape(B, C, K)[:, 0].sum(-1)  # noqa: E731
    assert bool((share0(logits - 1e-3 * grad) > share0(logits)).all())
    # a single channel: nothing to balance, no statistic
    post1 = Posterior(torch.softmax(torch.randn(B, 4, dtype=torch.float64), -1).reshape(B, 1, 4),
                      means[:, :1], variances[:, :1])  # fmt: skip
    dec1 = TransitionDecoder(spaces_for("toy1d-C2", channels=1), 16).double()
    a, stats1 = elbo_loss(post1, pm[:1], pv[:1], dec1, tg, alpha_kl=1e-3, beta_kl=1e-3, noise=noise[:, :1],
                          channel_balance=5.0)  # fmt: skip
    b, _ = elbo_loss(post1, pm[:1], pv[:1], dec1, tg, alpha_kl=1e-3, beta_kl=1e-3, noise=noise[:, :1])
    assert torch.equal(a, b) and "elbo/channel_usage_kl" not in stats1


def test_marginal_objective_corrects_a_confident_wrong_cluster():
    """With q(wrong) = 0.999 the ELBO's gradient on the logits nearly vanishes; the marginal
    objective's does not, and points toward the component that explains the data. How much
    larger it is depends on how much better that component fits under a given decoder, so
    the claim is checked over 16 random decoders, not one draw."""
    from stable_metarl.inference import Posterior

    sp = spaces_for("toy1d-C2", channels=1)
    B, D, best = 1, 8, 0
    means = torch.tensor([-3.0, 3.0, 1.0, -1.0], dtype=torch.float64).reshape(1, 1, 4, 1)
    onehot = torch.ones(B, D, 1, dtype=torch.float64)
    ratios = []
    for seed in range(16):
        dec = TransitionDecoder(sp, 16).double()
        torch.manual_seed(seed)
        with torch.no_grad():
            for p in dec.parameters():
                p.normal_(0.0, 0.5)
        s_, a_ = (torch.randn(B, D, 1, dtype=torch.float64) for _ in range(2))
        with torch.no_grad():  # the data are what component 0 predicts
            s_next, r = dec(s_, a_, onehot, means[0, 0, best].expand(B, D, 1))
        tg = DecodeTargets(s_, a_, r, s_next, torch.ones(B, D, dtype=torch.bool))
        grads = {}
        for objective in ("elbo", "marginal"):
            logits = torch.full((1, 1, 4), -4.0, dtype=torch.float64)
            logits[0, 0, (best + 1) % 4] = 4.0  # confident in another component
            logits.requires_grad_(True)
            post = Posterior(torch.softmax(logits, -1), means, torch.full_like(means, 1e-4))
            pm, pv = torch.zeros(1, 4, 1, dtype=torch.float64), torch.ones(1, 4, 1, dtype=torch.float64)
            loss, _ = elbo_loss(post, pm, pv, dec, tg, alpha_kl=0.0, beta_kl=0.0, objective=objective,
                                noise=torch.zeros_like(means))  # fmt: skip
            (grads[objective],) = torch.autograd.grad(loss, logits)
        assert grads["marginal"][0, 0, best] < 0, f"seed {seed}: descent must raise the best component"
        ratios.append(float(grads["marginal"][0, 0, best].abs() / grads["elbo"][0, 0, best].abs()))
    assert min(ratios) > 1.0, ratios
    assert np.median(ratios) > 20.0, ratios


def small_agent(**overrides):
    cfg = ExperimentConfig()
    apply_overrides(
        cfg,
        {
            "encoder.hidden": 8,
            "encoder.decoder_hidden": 8,
            "sac.hidden": 16,
            "encoder.batch_size": 16,
            "sac.batch_size": 16,
            **overrides,
        },
    )
    return StableAgent(cfg, Toy1D().symmetry), cfg


def filled_replay(agent, episodes=4, horizon=20):
    from stable_metarl.replay import EpisodicReplay

    rb = EpisodicReplay(10, horizon, 1, 1, agent.task_rep.dim, agent.task_rep.noise_dim)
    torch.manual_seed(0)
    rb.add(
        torch.randn(episodes, horizon, 1),
        torch.rand(episodes, horizon, 1) * 2 - 1,
        -torch.rand(episodes, horizon),
        torch.randn(episodes, horizon, 1),
        torch.arange(episodes),
        torch.randn(episodes, horizon + 1, agent.task_rep.dim),
        agent.task_rep.sample_noise(episodes),
    )
    return rb


def test_segment_decoding_stays_inside_the_task_that_was_active():
    agent, _ = small_agent(**{"encoder.decode": "segment", "encoder.window": 8})
    rb = filled_replay(agent, episodes=3, horizon=30)
    segment = torch.tensor([[0] * 10 + [1] * 10 + [2] * 10, [0] * 30, [0] * 25 + [1] * 5])
    rb.segment[:3] = segment
    torch.manual_seed(1)
    rows, times = torch.tensor([0, 0, 0, 1, 2] * 40), torch.tensor([3, 15, 29, 7, 27] * 40)
    tg = ElboTrainer(agent, agent.cfg.encoder).decode_targets(rb, rows, times)
    # recover each decoded step from its observation (the replay's observations are distinct)
    obs = rb.obs[rows][:, :, 0]  # (N, H)
    steps = (tg.s[:, :, 0, None] == obs[:, None, :]).float().argmax(-1)  # (N, T)
    for n in range(len(rows)):
        chosen = steps[n][tg.mask[n]]
        assert (segment[rows[n], chosen] == segment[rows[n], times[n]]).all()
    # past and future of the active segment both get decoded; a whole-episode task uses every step
    for (row, t), lo, hi in (((0, 15), 10, 19), ((1, 7), 0, 29), ((2, 27), 25, 29)):
        sel = (rows == row) & (times == t)
        chosen = steps[sel][tg.mask[sel]]
        assert chosen.min() == lo and chosen.max() == hi
    assert tg.mask[rows == 1].all()  # 32 candidates always hold 8 in a one-task episode
    # an old checkpoint without segments loads as one task per episode
    state = rb.state_dict()
    del state["segment"]
    rb.load_state_dict(state)
    assert (rb.segment == 0).all()


def test_mixed_decoding_takes_the_last_steps_and_steps_from_the_whole_episode():
    agent, _ = small_agent(**{"encoder.decode": "mixed", "encoder.window": 8})
    rb = filled_replay(agent, episodes=2, horizon=30)
    torch.manual_seed(1)
    rows, times = torch.tensor([0, 1] * 200), torch.tensor([20, 2] * 200)
    tg = ElboTrainer(agent, agent.cfg.encoder).decode_targets(rb, rows, times)
    obs = rb.obs[rows][:, :, 0]  # (N, H); the replay's observations are distinct
    steps = (tg.s[:, :, 0, None] == obs[:, None, :]).float().argmax(-1)  # (N, T)
    # the last 4 columns: the 4 steps up to t, masked where they would precede the episode
    assert (steps[rows == 0, 4:] == torch.arange(17, 21)).all() and tg.mask[rows == 0].all()
    assert (tg.mask[rows == 1, 4:] == torch.tensor([False, True, True, True])).all()
    assert (steps[rows == 1, 5:] == torch.arange(0, 3)).all()
    # the first 4: any step of the episode, the future included, never masked
    anywhere = steps[:, :4]
    assert tg.mask[:, :4].all() and anywhere.min() == 0 and anywhere.max() == 29
    assert (anywhere[rows == 0] > 20).any()


def test_gradients_reach_encoder_only_from_elbo():
    agent, _ = small_agent()
    rb = filled_replay(agent)
    inference = list(agent.encoder.parameters()) + list(agent.decoder.parameters())
    before = [p.detach().clone() for p in inference]
    policy_before = [p.detach().clone() for p in agent.sac.policy.parameters()]
    B = agent.cfg.sac.batch_size
    agent.sac.update(sac_batch(agent, rb, B, encode_on_the_fly=False))  # SAC step on buffer encodings
    # encodings computed by the encoder on the fly: still no gradient to it
    agent.sac.update(sac_batch(agent, rb, B, encode_on_the_fly=True))
    assert any(not torch.equal(a, b) for a, b in zip(policy_before, agent.sac.policy.parameters(), strict=True))
    assert all(torch.equal(a, b) for a, b in zip(before, inference, strict=True))
    assert all(p.grad is None for p in inference)
    ElboTrainer(agent, agent.cfg.encoder).step(rb)
    assert any(not torch.equal(a, b) for a, b in zip(before, agent.encoder.parameters(), strict=False))
    assert all(p.grad is not None for p in agent.encoder.parameters() if p.requires_grad)
    assert all(p.grad is not None for p in agent.decoder.parameters())


def test_trivial_group_agent_is_plain():
    agent, _ = small_agent(**{"env.group": "trivial"})
    assert agent.spaces.group.order == 1
    eq, _ = small_agent()
    n_plain = sum(p.numel() for p in agent.sac.critic.parameters())
    n_eq = sum(p.numel() for p in eq.sac.critic.parameters())
    assert n_eq < n_plain  # equivariant weights are shared across the group


def test_reward_gradient_input_is_displacement_times_reward_change():
    sp = spaces_for("toy2d-C4")
    enc = MixtureEncoder(sp, 16, reward_gradient_scale=3.0)
    d, a = sp.state.dim, sp.action.dim
    tr = torch.randn(4, sp.transition.dim)
    s, s_next, dr = tr[:, :d], tr[:, d + a + 1 : 2 * d + a + 1], tr[:, -1:]
    x = enc.gru_input(tr)
    assert x.shape[-1] == sp.transition.dim + d
    assert torch.allclose(x[:, -d:], 3.0 * (s_next - s) * dr)
    assert torch.allclose(x[:, :-d], tr * enc.input_scale)  # the transition itself, scaled as without it


def test_reward_slope_input_keeps_its_size_at_any_speed():
    sp = spaces_for("toy1d-C2")
    enc = MixtureEncoder(sp, 16, reward_slope_scale=2.0, reward_slope_min_step=0.02)
    d, a = sp.state.dim, sp.action.dim
    # a step of length v toward a goal on the right with the reward -|x - g|: the change is +v
    speeds = torch.tensor([0.2, 0.05, 0.01, 0.0])
    tr = torch.zeros(len(speeds), sp.transition.dim)
    tr[:, d + a + 1] = speeds  # s' - s, from s = 0
    tr[:, -1] = speeds  # r - r_prev
    x = enc.gru_input(tr)
    assert x.shape[-1] == sp.transition.dim + d
    expected = 2.0 * speeds**2 / (speeds**2 + 0.02**2)  # near 2 for real steps, 0 standing still
    assert torch.allclose(x[:, -1], expected)
    assert x[0, -1] > 1.95 and x[1, -1] > 1.7 and x[3, -1] == 0
    both = MixtureEncoder(sp, 16, reward_gradient_scale=3.0, reward_slope_scale=2.0).gru_input(tr)
    assert both.shape[-1] == sp.transition.dim + 2 * d  # gradient, then slope
    assert torch.allclose(both[:, -1], x[:, -1]) and torch.allclose(both[:, -2], 3.0 * speeds**2)


def test_reward_slope_input_refuses_a_state_representation_it_would_break():
    # |s' - s| is invariant only under an orthogonal L: M = [[1, 1], [0, -1]] squares to the
    # identity (a C2 representation) but stretches vectors
    sp = spaces_for("toy1d-C2")
    M = np.array([[1.0, 1.0], [0.0, -1.0]])
    skewed = Representation(sp.group, np.stack([np.eye(2), M]), name="skewed")
    with pytest.raises(ValueError, match="orthogonal state representation"):
        MixtureEncoder(dataclasses.replace(sp, state=skewed), 16, reward_slope_scale=1.0)
    MixtureEncoder(sp, 16, reward_slope_scale=1.0)  # Toy1D's sign flip is orthogonal
