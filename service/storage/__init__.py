"""The storage edge: a monitor's MCAP logs (raw frames and indicator records).

The only package that imports ``mcap`` (and, through it, ``zstandard``). Layout, guarantees
and measured figures: ``docs/storage.md``. Each name has one home; import it from there.

==================  ==========================================================================
``layout``          every constant of the log layout: MCAP magic and footer, record-size
                    limit, metadata record names, schema names, topics, recovery suffixes
``errors``          ``StorageError`` and its subclasses ``LogReadError``, ``FrameMessageError``
``frame_codec``     the ``clearmon.Frame`` protobuf message: field table, descriptor,
                    encoder, decoder (``LoggedFrame``)
``record_codec``    indicator records as JSON and their inlined JSON Schema
``evidence_codec``  evidence snapshots as JSON and their inlined JSON Schema
``writer``          starting a file with the ``mcap`` library's writer
``logger``          ``McapLogger``: rotated, flushed, fsynced files; storage errors never raise
``spans``           what a split-layout file holds (``clearmon.spans``): written, parsed
``retention``       the retention policy: which closed frames files are removed, the removal log
``recovery``        rewriting files cut short into complete, indexed files
``chunks``          opening chunks with bounded memory (declared size checked, capped inflate)
``scan``            one bounded pass over a file (cut ones too) and whether it was closed
``reader``          frames, records, evidence, metadata and history, decoded from scans
==================  ==========================================================================
"""
