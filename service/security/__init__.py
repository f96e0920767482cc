"""Securing a clearmon plant: certificates, identities and the Zenoh config of each process.

==================  =========================================================================
``certs``           a plant CA and one key, certificate and password per identity
                    (the ``cryptography`` package); files in one credentials directory
``identities``      the plant's identities file (TOML): who connects, with which role,
                    machine and sensors; no secrets
``acl``             Zenoh ``access_control`` rules of each role, deny by default
``zenoh_config``    the Zenoh JSON5 config of one process: TLS (mutual TLS optional),
                    user/password authentication and, on a listener, the ACL
==================  =========================================================================

Nothing here imports Zenoh: the configs are plain data written as JSON5 (JSON is JSON5), and
every process still loads its file through ``--zenoh-config``. ``clearmon deploy`` is the
command line over these modules (``docs/deploy.md``).
"""
