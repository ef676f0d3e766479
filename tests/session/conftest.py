"""What the session tests share: a recording's rows read back."""
import numpy as np

from studio.recording import open_session


def recorded_rows(folder):
    """The recorded session in `folder` (opened) and its SIGNALS as rows (ticks, sum of sizes), in
    SIGNALS' order, as the session's record task packed them."""
    from studio.session import record

    back = open_session(folder)
    columns = []
    for signal, size, _ in record.SIGNALS:
        t, values = back.signal(signal)
        columns.append(np.asarray(values, float).reshape(len(t), size))
    return back, np.hstack(columns)
