"""Zenoh ``access_control`` of a listener, deny by default, from the identities of a plant.

Zenoh enforces access control on the node that holds the config, on each link to a remote
node: ``ingress`` is what the remote node sends in, ``egress`` what this node sends out to
it. A rule allows a message when one of its key expressions *includes* the message's key
expression (so a rule on ``clearmon/m/*/indicators`` covers a subscription to that pattern and
to one bearing). A remote node matches its identity's subject by Zenoh user name and, with
mutual TLS, by certificate common name too (both must match), over TLS links only. Anything
no rule allows is dropped (``default_permission: deny``), and a node matching no subject may
do nothing at all.

What each role may do through the listener (``M`` its machine, ``S`` its sensors, ``N`` its
name, ``*`` any one chunk):

=========  ===========  ===============================  ==================================
role       flow         messages                         key expressions
=========  ===========  ===============================  ==================================
sensor     in           put                              ``clearmon/M/S/frames``
sensor     out          declare_subscriber               ``clearmon/M/*/frames`` (it sees
                                                         that a monitor listens)
monitor    in           declare_subscriber               ``clearmon/M/*/frames``
monitor    out          put                              ``clearmon/M/*/frames``
monitor    in           put                              ``clearmon/M/*/indicators``,
                                                         ``clearmon/M/@status/N``
monitor    in           declare_queryable, reply         ``clearmon/M/*/trend``,
                                                         ``clearmon/M/@monitor/N/info``,
                                                         ``clearmon/M/@monitor/N/health_reset``
monitor    out          query                            ``clearmon/*/*/trend``,
                                                         ``clearmon/*/@monitor/*/info``,
                                                         ``clearmon/M/@monitor/*/health_reset``
monitor    in           liveliness_token                 ``clearmon/M/@alive/N``
monitor    out          declare_subscriber               the API's subscriptions
api        in           declare_subscriber               ``clearmon/*/*/indicators``,
                                                         ``clearmon/*/@status/*``
api        out          put                              the same
api        in           query                            ``clearmon/*/*/trend``,
                                                         ``clearmon/*/@monitor/*/info``,
                                                         ``clearmon/*/@monitor/*/health_reset``,
                                                         ``clearmon/@notify/*/alarms``,
                                                         ``.../ack``, ``.../shelve``
api        out          reply, declare_queryable         the same
api        in           declare_liveliness_subscriber,   ``clearmon/*/@alive/*``
                        liveliness_query
api        out          liveliness_token                 ``clearmon/*/@alive/*``
notifier   in           declare_subscriber               ``clearmon/*/*/indicators``,
                                                         ``clearmon/*/@status/*``
notifier   out          put                              the same
notifier   in           declare_liveliness_subscriber,   ``clearmon/*/@alive/*``
                        liveliness_query
notifier   out          liveliness_token                 ``clearmon/*/@alive/*``
notifier   in           declare_queryable, reply         ``clearmon/@notify/N/alarms``,
                                                         ``.../ack``, ``.../shelve``
notifier   out          query                            ``clearmon/@notify/*/alarms``,
                                                         ``.../ack``, ``.../shelve`` (the
                                                         API's wildcard queries)
notifier   in           liveliness_token                 ``clearmon/@notify/N/@alive``
router     both         everything                       ``clearmon/**`` (routers of one
                                                         plant trust each other)
=========  ===========  ===============================  ==================================

Monitors receive queries on any machine's keys (the API asks ``clearmon/*/@monitor/*/info``
and Zenoh routes the wildcard query as asked); they can answer only on their own keys. The
health reset is the one command: only the API may send it (``clearmon/M/@monitor/*/health_reset``,
the key of :func:`schemas.keys.health_reset`), a monitor receives it for its own machine only and
serves and answers it on its own key only; no other role may query it. A monitor still refuses it
unless started with ``--allow-reset``. The notifier (``clearmon notify``) reads what the API
reads and serves its alarm journal on its own keys; only the API may query them (acknowledge,
shelve).

References
----------
Zenoh 1.x access control: https://zenoh.io/docs/manual/access-control/
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from schemas import keys
from service.security.identities import Identity, check_unique

#: Every message type Zenoh's access control knows.
ALL_MESSAGES: tuple[str, ...] = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)

Grant = tuple[str, tuple[str, ...], tuple[str, ...]]  # flow, messages, key expressions


def grants(ident: Identity) -> list[Grant]:
    """What ``ident`` may send in and receive through a listener (module table).

    Parameters
    ----------
    ident : Identity

    Returns
    -------
    list of (flow, messages, key_exprs)
        ``flow`` is ``ingress`` or ``egress`` from the listener's side.
    """
    m, n = ident.machine, ident.name
    if ident.role == "sensor":
        assert m is not None
        own = tuple(keys.frames(m, s) for s in ident.sensors) or (keys.frames(m, "*"),)
        return [
            ("ingress", ("put",), own),
            ("egress", ("declare_subscriber",), (keys.frames(m, "*"),)),
        ]
    api_subs = (keys.indicators("*", "*"), keys.status("*", "*"))
    queries = (keys.trend("*", "*"), keys.monitor_info("*", "*"))
    resets = (keys.health_reset("*", "*"),)
    if ident.role == "monitor":
        assert m is not None
        return [
            ("ingress", ("declare_subscriber",), (keys.frames(m, "*"),)),
            ("egress", ("put",), (keys.frames(m, "*"),)),
            ("ingress", ("put",), (keys.indicators(m, "*"), keys.status(m, n))),
            (
                "ingress",
                ("declare_queryable", "reply"),
                (keys.trend(m, "*"), keys.monitor_info(m, n), keys.health_reset(m, n)),
            ),
            ("egress", ("query",), (*queries, keys.health_reset(m, "*"))),
            ("ingress", ("liveliness_token",), (keys.alive(m, n),)),
            ("egress", ("declare_subscriber",), api_subs),
        ]
    alive = (keys.alive("*", "*"),)
    journal = (keys.notify_alarms("*"), keys.notify_ack("*"), keys.notify_shelve("*"))
    if ident.role == "api":
        return [
            ("ingress", ("declare_subscriber",), api_subs),
            ("egress", ("put",), api_subs),
            ("ingress", ("query",), (*queries, *resets, *journal)),
            ("egress", ("reply", "declare_queryable"), (*queries, *resets, *journal)),
            ("ingress", ("declare_liveliness_subscriber", "liveliness_query"), alive),
            ("egress", ("liveliness_token",), alive),
        ]
    if ident.role == "notifier":
        own = (keys.notify_alarms(n), keys.notify_ack(n), keys.notify_shelve(n))
        return [
            ("ingress", ("declare_subscriber",), api_subs),
            ("egress", ("put",), api_subs),
            ("ingress", ("declare_liveliness_subscriber", "liveliness_query"), alive),
            ("egress", ("liveliness_token",), alive),
            ("ingress", ("declare_queryable", "reply"), own),
            ("egress", ("query",), journal),  # queries arrive as the API asks: wildcards
            ("ingress", ("liveliness_token",), (keys.notify_alive(n),)),
        ]
    if ident.role == "router":
        everything = (f"{keys.ROOT}/**",)
        return [("ingress", ALL_MESSAGES, everything), ("egress", ALL_MESSAGES, everything)]
    raise ValueError(f"unknown role {ident.role!r}")  # pragma: no cover - validated earlier


def access_control(identities: Sequence[Identity], *, mtls: bool) -> dict[str, Any]:
    """The ``access_control`` block of a listener's Zenoh config.

    Parameters
    ----------
    identities : sequence of Identity
        Who may connect (unique names).
    mtls : bool
        Whether subjects also match the certificate common name (mutual TLS on).

    Returns
    -------
    dict
        ``{"enabled": True, "default_permission": "deny", "rules", "subjects", "policies"}``.

    Raises
    ------
    service.security.identities.IdentitiesError
        For duplicate names; ValueError for an empty list (Zenoh needs rules, subjects and
        policies: deny-all is ``enabled`` with no identity, which this function refuses).
    """
    if not identities:
        raise ValueError("access control needs at least one identity")
    check_unique(identities)
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for ident in identities:
        subject: dict[str, Any] = {
            "id": f"{ident.name}",
            "usernames": [ident.name],
            "link_protocols": ["tls"],
        }
        if mtls:
            subject["cert_common_names"] = [ident.name]
        subjects.append(subject)
        ids = []
        for i, (flow, messages, kes) in enumerate(grants(ident)):
            rid = f"{ident.name}#{i}"
            rules.append(
                {
                    "id": rid,
                    "messages": list(messages),
                    "flows": [flow],
                    "permission": "allow",
                    "key_exprs": list(kes),
                }
            )
            ids.append(rid)
        policies.append(
            {"id": f"{ident.role}:{ident.name}", "rules": ids, "subjects": [ident.name]}
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
