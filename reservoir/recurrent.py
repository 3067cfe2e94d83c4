"""Trained networks to compare the reservoir with (issue 22): a GRU, an LSTM and a memoryless
MLP, as pure functions of a parameter pytree.

Each maps inputs (T, n_inputs) to class logits (T, n_classes), causally: the output at t
sees inputs up to t only. The recurrent state starts from zero at every trajectory start
(``restart``, as the reservoir's harvest does), and the whole sequence runs in one
``lax.scan``. The input projection of every step is one matrix product before the scan;
inside it only the recurrent product remains. Initialisation as usual for these cells:
Glorot-uniform input and output weights, orthogonal recurrent weights, zero biases (the
LSTM's forget gate at +1).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

KINDS = ("gru", "lstm", "mlp")
_GATES = {"gru": 3, "lstm": 4, "mlp": 1}


def init_params(key: jax.Array, kind: str, n_inputs: int, hidden: int, n_classes: int) -> dict:
    """The parameters of one network: ``W`` (n_inputs, g * hidden), ``U`` (hidden, g * hidden;
    recurrent kinds), ``b`` (g * hidden,), ``V`` (hidden, n_classes), ``c`` (n_classes,)."""
    if kind not in KINDS:
        raise ValueError(f"kind = {kind!r}: must be one of {', '.join(KINDS)}")
    g = _GATES[kind]
    k_in, k_rec, k_out = jax.random.split(key, 3)
    glorot, orthogonal = jax.nn.initializers.glorot_uniform(), jax.nn.initializers.orthogonal()
    params = {"W": glorot(k_in, (n_inputs, g * hidden)), "b": jnp.zeros(g * hidden),
              "V": glorot(k_out, (hidden, n_classes)), "c": jnp.zeros(n_classes)}
    if kind != "mlp":
        # one orthogonal block per gate
        params["U"] = jnp.concatenate([orthogonal(k, (hidden, hidden)) for k in jax.random.split(k_rec, g)], axis=1)
    if kind == "lstm":
        params["b"] = params["b"].at[hidden:2 * hidden].set(1.0)      # gates i, f, g, o: forget at +1
    return params


def _gru_cell(U, hidden):
    def cell(h, x):                      # x: the step's input projection W u + b (3 hidden)
        hu = h @ U
        z = jax.nn.sigmoid(x[:hidden] + hu[:hidden])
        r = jax.nn.sigmoid(x[hidden:2 * hidden] + hu[hidden:2 * hidden])
        n = jnp.tanh(x[2 * hidden:] + r * hu[2 * hidden:])
        return (1.0 - z) * n + z * h
    return cell


def _lstm_cell(U, hidden):
    def cell(hc, x):
        h, c = hc
        a = x + h @ U
        i, f = jax.nn.sigmoid(a[:hidden]), jax.nn.sigmoid(a[hidden:2 * hidden])
        g, o = jnp.tanh(a[2 * hidden:3 * hidden]), jax.nn.sigmoid(a[3 * hidden:])
        c = f * c + i * g
        return o * jnp.tanh(c), c
    return cell


def hidden_states(params: dict, kind: str, inputs: jax.Array, restart: jax.Array) -> jax.Array:
    """(T, hidden) hidden layer of the network over ``inputs`` (T, n_inputs); ``restart``
    (T,) bool: the recurrent state is zero before the step where it is True."""
    projected = inputs @ params["W"] + params["b"]
    if kind == "mlp":
        return jax.nn.relu(projected)
    hidden = params["U"].shape[0]
    if kind == "gru":
        cell = _gru_cell(params["U"], hidden)

        def step(h, xs):
            x, r = xs
            h = cell(jnp.where(r, 0.0, h), x)
            return h, h
        init = jnp.zeros(hidden, projected.dtype)
    else:
        cell = _lstm_cell(params["U"], hidden)

        def step(hc, xs):
            x, r = xs
            hc = cell(jax.tree.map(lambda v: jnp.where(r, 0.0, v), hc), x)
            return hc, hc[0]
        init = (jnp.zeros(hidden, projected.dtype),) * 2
    _, hs = jax.lax.scan(step, init, (projected, restart))
    return hs


def logits(params: dict, kind: str, inputs: jax.Array, restart: jax.Array) -> jax.Array:
    """(T, n_classes) class scores of the network over ``inputs`` (see :func:`hidden_states`)."""
    return hidden_states(params, kind, inputs, restart) @ params["V"] + params["c"]
