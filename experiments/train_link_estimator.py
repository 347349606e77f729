"""Train the CPF's learned link estimator on synthetic contacts and ship its checkpoint.

    python -m experiments.train_link_estimator [--train 40000 --test 3000 --steps 8000]
        [--out results/checkpoints/link_estimator] [--use-q]

The contacts come from `blindjax.contact.synthetic.synthetic_contacts` (its docstring
says how and why synthetic); training seeds and held-out seeds differ. Writes the orbax
checkpoint, config.json and metrics.json (held-out accuracy overall and per link, the
settings, the time) under --out. About a minute on a 2-core CPU.
"""

from __future__ import annotations

import argparse
import time

from tqdm import tqdm

import blindjax.robot as robot_lib
from blindjax.contact import link_estimator as le
from blindjax.contact import synthetic as synth


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--train", type=int, default=40000, help="training contacts")
    ap.add_argument("--test", type=int, default=3000, help="held-out contacts")
    ap.add_argument("--steps", type=int, default=8000, help="optimizer steps (batch 256)")
    ap.add_argument("--window", type=int, default=32, help="residual samples read")
    ap.add_argument("--use-q", action="store_true", help="also read sin q, cos q")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=le.SHIPPED, help="checkpoint directory")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    robot = robot_lib.ur10e()
    contacts = synth.SyntheticConfig(window=args.window)
    config = le.LinkEstimatorConfig(window=args.window, use_q=args.use_q)
    train = synth.synthetic_contacts(robot, args.train, 2 * args.seed, contacts)
    test = synth.synthetic_contacts(robot, args.test, 2 * args.seed + 1, contacts)
    t_data = time.perf_counter() - t0
    with tqdm(total=args.steps, desc="link estimator", unit="step") as bar:
        def progress(step, loss):
            bar.update(100)
            bar.set_postfix(loss=f"{loss:.3f}")

        model = le.train(train, config, steps=args.steps, seed=args.seed, progress=progress)
    metrics = le.accuracy(le.LinkEstimator(model, config), test)
    metrics.update(n_train=args.train, steps=args.steps, seed=args.seed, data_s=round(t_data, 1),
                   total_s=round(time.perf_counter() - t0, 1),
                   synthetic=dict(window=contacts.window, force_n=contacts.force_n,
                                  rise_s=contacts.rise_s, reaction_s=contacts.reaction_s,
                                  mu=contacts.mu, model_error=contacts.model_error),
                   date=time.strftime("%Y-%m-%d %H:%M:%S"))
    path = le.save(args.out, model, config, metrics)
    per_link = ", ".join(f"{k}: {v:.2f}" for k, v in metrics["per_link"].items())
    print(f"held-out accuracy {metrics['accuracy']:.3f} (per link {per_link}) on {metrics['n']} "
          f"contacts -> {path}")


if __name__ == "__main__":
    main()
